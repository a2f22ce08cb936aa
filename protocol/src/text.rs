//! Text that a peer wrote, made safe to log and print: control characters (ESC, newline,
//! C1 codes) and the bidirectional overrides are escaped, and the length is capped.
//!
//! A worker's name, host, CPU model and OS, and its error strings, reach the master's
//! log and every `rayfarm status`: raw, an ESC sequence would drive the reader's terminal
//! and a newline would forge a log line. The master escapes what peers report when it
//! receives it, and the CLI again when it prints, so neither trusts the other.

/// Most characters kept of a name a peer reports (node name, host, CPU model, OS): host
/// names are at most 253, CPU brand strings and OS names far less.
pub const MAX_NAME: usize = 256;

/// Most characters kept of an error or a reason a peer reports.
pub const MAX_MESSAGE: usize = 4096;

/// `s` with every character that could drive a terminal written as a Rust escape
/// (`\n`, `\u{1b}`). Printable text, non-ASCII letters included, is unchanged, and so
/// is a string that `escape` returned.
pub fn escape(s: &str) -> String {
    escape_cut(s, usize::MAX)
}

/// [`escape`], cut to `max` characters (at least 1; the last one `…` when cut).
pub fn escape_cut(s: &str, max: usize) -> String {
    let max = max.max(1);
    let mut out: Vec<char> = Vec::with_capacity(s.len().min(max.saturating_add(8)));
    for c in s.chars() {
        if drives_terminal(c) {
            out.extend(c.escape_default());
        } else {
            out.push(c);
        }
        if out.len() > max {
            out.truncate(max - 1);
            out.push('…');
            break;
        }
    }
    out.into_iter().collect()
}

/// Whether `s` holds nothing that [`escape`] would change.
pub fn is_safe(s: &str) -> bool {
    !s.chars().any(drives_terminal)
}

/// Control characters (C0, DEL, C1) and the bidirectional embeddings, overrides and
/// isolates, which reorder what a terminal shows.
fn drives_terminal(c: char) -> bool {
    c.is_control() || matches!(c, '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}')
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn escapes_and_newlines_are_written_out() {
        let forged = "w\u{1b}[2J\u{1b}]0;pwned\u{7}\nINFO master: job 1 done";
        let safe = escape(forged);
        assert_eq!(
            safe,
            "w\\u{1b}[2J\\u{1b}]0;pwned\\u{7}\\nINFO master: job 1 done"
        );
        assert!(is_safe(&safe) && !is_safe(forged));
        assert_eq!(escape(&safe), safe);
    }

    #[test]
    fn c1_codes_and_bidi_overrides_are_escaped_and_letters_kept() {
        assert_eq!(escape("a\u{9b}31m"), "a\\u{9b}31m");
        assert_eq!(escape("x\u{202e}gpj.exe"), "x\\u{202e}gpj.exe");
        assert_eq!(escape("Ryzen™ 9 — Zürich"), "Ryzen™ 9 — Zürich");
    }

    #[test]
    fn long_text_is_cut_and_short_text_kept_whole() {
        let long = "é".repeat(10 * MAX_NAME);
        let cut = escape_cut(&long, MAX_NAME);
        assert_eq!(cut.chars().count(), MAX_NAME);
        assert!(cut.ends_with('…'));
        assert_eq!(escape_cut(&cut, MAX_NAME), cut);
        let exact = "é".repeat(MAX_NAME);
        assert_eq!(escape_cut(&exact, MAX_NAME), exact);
        // An escape counts its characters, and is cut like any.
        assert_eq!(escape_cut("ab\n", 3), "ab…");
        assert_eq!(escape_cut("ab\n", 4), "ab\\n");
    }
}
