//! Tokens of the pbrt-v4 scene format, each with its line and column.
//!
//! Owns the character-level rules only: `#` comments, double-quoted strings (with pbrt's
//! escapes), `[` `]`, and bare words (directive names, numbers, `true`/`false`). It borrows
//! from the source and allocates nothing per token; it must not know what a directive means.
//!
//! pbrt-v4's `Include` splices the included file's tokens into the including file's stream,
//! so the directive that ends an included file may take its parameters from the lines after
//! the `Include` (pbrt-v4's smoke-plume does). A lexer over an included file is therefore
//! made with its includer as a [`TokenSource`]: once its own text is used up it hands out
//! the includer's tokens, and each token remembers which of the two it came from so that
//! its location names the right file.

use std::path::Path;
use std::sync::Arc;

use super::ParseError;

/// A position in a scene file, kept by everything that may be reported later.
#[derive(Clone, Debug, PartialEq, Eq)]
pub(crate) struct FileLoc {
    /// The file (shared by every location in it).
    pub(crate) file: Arc<Path>,
    /// 1-based line.
    pub(crate) line: u32,
    /// 1-based column, counted in characters.
    pub(crate) column: u32,
}

impl FileLoc {
    /// An error at this location.
    pub(crate) fn error(&self, message: impl Into<String>) -> ParseError {
        ParseError {
            file: self.file.to_path_buf(),
            line: self.line,
            column: self.column,
            message: message.into(),
        }
    }

    /// A warning line `file:line:col: message`.
    pub(crate) fn warning(&self, message: impl std::fmt::Display) -> String {
        format!("{self}: {message}")
    }
}

impl std::fmt::Display for FileLoc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}:{}:{}", self.file.display(), self.line, self.column)
    }
}

/// What a token is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum TokenKind {
    /// `[`
    Open,
    /// `]`
    Close,
    /// A double-quoted string; `text` excludes the quotes and is still escaped.
    Str,
    /// Anything else up to whitespace, a bracket, a quote or `#`.
    Word,
}

/// One token, borrowing its text from the source.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Token<'a> {
    /// Its kind.
    pub(crate) kind: TokenKind,
    /// Its text (for strings, between the quotes, escapes not yet resolved).
    pub(crate) text: &'a str,
    /// 1-based line of its first character.
    pub(crate) line: u32,
    /// 1-based column of its first character.
    pub(crate) column: u32,
    /// Include depth of the lexer whose text it is (0: the top-level file).
    pub(crate) depth: u32,
}

impl Token<'_> {
    /// The string's value with pbrt's escapes (`\n`, `\t`, `\\`, `\"`, ...) resolved.
    pub(crate) fn unescaped(&self) -> String {
        if !self.text.contains('\\') {
            return self.text.to_string();
        }
        let mut out = String::with_capacity(self.text.len());
        let mut chars = self.text.chars();
        while let Some(c) = chars.next() {
            if c != '\\' {
                out.push(c);
                continue;
            }
            match chars.next() {
                Some('n') => out.push('\n'),
                Some('t') => out.push('\t'),
                Some('r') => out.push('\r'),
                Some('b') => out.push('\u{8}'),
                Some('f') => out.push('\u{c}'),
                Some(other) => out.push(other),
                None => {}
            }
        }
        out
    }

    /// A short description for error messages.
    pub(crate) fn describe(&self) -> String {
        match self.kind {
            TokenKind::Open => "'['".into(),
            TokenKind::Close => "']'".into(),
            TokenKind::Str => format!("\"{}\"", self.text),
            TokenKind::Word => format!("'{}'", self.text),
        }
    }
}

/// What an included file's lexer reads once its own text is used up: the includer's stream.
pub(crate) trait TokenSource<'a> {
    /// The next token without consuming it.
    fn peek_token(&mut self) -> Result<Option<Token<'a>>, ParseError>;
    /// The next token.
    fn take_token(&mut self) -> Result<Option<Token<'a>>, ParseError>;
    /// The location of `token`, one of this source's (or its includers').
    fn token_loc(&self, token: &Token<'_>) -> FileLoc;
    /// The location just past the last token.
    fn stream_end(&self) -> FileLoc;
}

impl<'a, 'p: 'a> TokenSource<'a> for Lexer<'p> {
    fn peek_token(&mut self) -> Result<Option<Token<'a>>, ParseError> {
        self.peek()
    }
    fn take_token(&mut self) -> Result<Option<Token<'a>>, ParseError> {
        self.next_token()
    }
    fn token_loc(&self, token: &Token<'_>) -> FileLoc {
        self.loc(token)
    }
    fn stream_end(&self) -> FileLoc {
        self.end_loc()
    }
}

/// Splits a source string into [`Token`]s.
pub(crate) struct Lexer<'a> {
    src: &'a str,
    pos: usize,
    line: u32,
    column: u32,
    file: Arc<Path>,
    /// Only ever one of this lexer's own tokens (the includer's stay in the includer).
    peeked: Option<Token<'a>>,
    /// Include depth: 0 for the top-level file.
    depth: u32,
    /// The includer, whose tokens follow this file's.
    includer: Option<&'a mut (dyn TokenSource<'a> + 'a)>,
}

impl<'a> Lexer<'a> {
    /// A lexer over `src`, whose locations name `file`.
    pub(crate) fn new(src: &'a str, file: Arc<Path>) -> Self {
        Self {
            src,
            pos: 0,
            line: 1,
            column: 1,
            file,
            peeked: None,
            depth: 0,
            includer: None,
        }
    }

    /// A lexer over the included file `src` (named `file`) whose stream continues with the
    /// tokens of `includer` after its own.
    pub(crate) fn included<'p: 'a>(
        src: &'a str,
        file: Arc<Path>,
        includer: &'a mut Lexer<'p>,
    ) -> Self {
        let depth = includer.depth + 1;
        Self {
            depth,
            includer: Some(includer),
            ..Self::new(src, file)
        }
    }

    /// Whether this lexer's own text holds no further token (the includer's may follow):
    /// where the directives of an included file end.
    pub(crate) fn own_text_done(&mut self) -> Result<bool, ParseError> {
        if self.peeked.is_none() {
            self.peeked = self.scan()?;
        }
        Ok(self.peeked.is_none())
    }

    /// The location of `token`.
    pub(crate) fn loc(&self, token: &Token<'_>) -> FileLoc {
        match &self.includer {
            Some(inc) if token.depth != self.depth => inc.token_loc(token),
            _ => FileLoc {
                file: self.file.clone(),
                line: token.line,
                column: token.column,
            },
        }
    }

    /// The location just past the last token (for "unexpected end of file").
    pub(crate) fn end_loc(&self) -> FileLoc {
        match &self.includer {
            Some(inc) if self.pos >= self.src.len() => inc.stream_end(),
            _ => FileLoc {
                file: self.file.clone(),
                line: self.line,
                column: self.column,
            },
        }
    }

    /// The next token without consuming it.
    pub(crate) fn peek(&mut self) -> Result<Option<Token<'a>>, ParseError> {
        if self.peeked.is_none() {
            self.peeked = self.scan()?;
        }
        match (self.peeked, &mut self.includer) {
            (None, Some(inc)) => inc.peek_token(),
            (t, _) => Ok(t),
        }
    }

    /// The next token.
    pub(crate) fn next_token(&mut self) -> Result<Option<Token<'a>>, ParseError> {
        let own = match self.peeked.take() {
            Some(t) => Some(t),
            None => self.scan()?,
        };
        match (own, &mut self.includer) {
            (None, Some(inc)) => inc.take_token(),
            (t, _) => Ok(t),
        }
    }

    fn bump(&mut self, c: char) {
        self.pos += c.len_utf8();
        if c == '\n' {
            self.line += 1;
            self.column = 1;
        } else {
            self.column += 1;
        }
    }

    fn scan(&mut self) -> Result<Option<Token<'a>>, ParseError> {
        // Skip whitespace and comments.
        loop {
            let Some(c) = self.src[self.pos..].chars().next() else {
                return Ok(None);
            };
            if c.is_whitespace() {
                self.bump(c);
            } else if c == '#' {
                while let Some(c) = self.src[self.pos..].chars().next() {
                    if c == '\n' {
                        break;
                    }
                    self.bump(c);
                }
            } else {
                break;
            }
        }
        let (line, column) = (self.line, self.column);
        let start = self.pos;
        let c = self.src[self.pos..].chars().next().expect("checked above");
        let depth = self.depth;
        let token = |kind, text| Token {
            kind,
            text,
            line,
            column,
            depth,
        };
        match c {
            '[' => {
                self.bump(c);
                Ok(Some(token(TokenKind::Open, &self.src[start..self.pos])))
            }
            ']' => {
                self.bump(c);
                Ok(Some(token(TokenKind::Close, &self.src[start..self.pos])))
            }
            '"' => {
                self.bump(c);
                let body = self.pos;
                loop {
                    let Some(c) = self.src[self.pos..].chars().next() else {
                        return Err(self.error_at(line, column, "unterminated string"));
                    };
                    match c {
                        '"' => break,
                        '\n' => {
                            return Err(self.error_at(line, column, "newline inside a string"));
                        }
                        '\\' => {
                            self.bump(c);
                            if let Some(e) = self.src[self.pos..].chars().next() {
                                self.bump(e);
                            }
                        }
                        _ => self.bump(c),
                    }
                }
                let text = &self.src[body..self.pos];
                self.bump('"');
                Ok(Some(token(TokenKind::Str, text)))
            }
            _ => {
                // Bytes suffice: every delimiter is ASCII, so a multi-byte char is never one.
                let bytes = self.src.as_bytes();
                let mut end = self.pos;
                while end < bytes.len()
                    && !matches!(
                        bytes[end],
                        b' ' | b'\t' | b'\r' | b'\n' | b'[' | b']' | b'"' | b'#'
                    )
                {
                    end += 1;
                }
                let text = &self.src[start..end];
                self.column += text.chars().count() as u32;
                self.pos = end;
                Ok(Some(token(TokenKind::Word, text)))
            }
        }
    }

    fn error_at(&self, line: u32, column: u32, message: &str) -> ParseError {
        ParseError {
            file: self.file.to_path_buf(),
            line,
            column,
            message: message.into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tokens(src: &str) -> Vec<(TokenKind, String, u32, u32)> {
        let mut lexer = Lexer::new(src, Arc::from(Path::new("t.pbrt")));
        let mut out = Vec::new();
        while let Some(t) = lexer.next_token().unwrap() {
            out.push((t.kind, t.text.to_string(), t.line, t.column));
        }
        out
    }

    #[test]
    fn tokens_carry_line_and_column() {
        let toks = tokens("Shape \"sphere\"\n  \"float radius\" [ 2 ] # comment\nWorldBegin");
        assert_eq!(toks[0], (TokenKind::Word, "Shape".into(), 1, 1));
        assert_eq!(toks[1], (TokenKind::Str, "sphere".into(), 1, 7));
        assert_eq!(toks[2], (TokenKind::Str, "float radius".into(), 2, 3));
        assert_eq!(toks[3], (TokenKind::Open, "[".into(), 2, 18));
        assert_eq!(toks[4], (TokenKind::Word, "2".into(), 2, 20));
        assert_eq!(toks[5], (TokenKind::Close, "]".into(), 2, 22));
        assert_eq!(toks[6], (TokenKind::Word, "WorldBegin".into(), 3, 1));
        assert_eq!(toks.len(), 7);
    }

    #[test]
    fn brackets_need_no_spaces() {
        let toks = tokens("[1 2]\"a\"");
        let kinds: Vec<_> = toks.iter().map(|t| t.0).collect();
        assert_eq!(
            kinds,
            [
                TokenKind::Open,
                TokenKind::Word,
                TokenKind::Word,
                TokenKind::Close,
                TokenKind::Str
            ]
        );
    }

    #[test]
    fn unterminated_string_is_an_error_at_its_start() {
        let mut lexer = Lexer::new("  \"abc", Arc::from(Path::new("t.pbrt")));
        let err = lexer.next_token().unwrap_err();
        assert_eq!((err.line, err.column), (1, 3));
    }

    #[test]
    fn escapes_are_resolved() {
        let mut lexer = Lexer::new(r#""a\"b\\c""#, Arc::from(Path::new("t.pbrt")));
        let t = lexer.next_token().unwrap().unwrap();
        assert_eq!(t.unescaped(), "a\"b\\c");
    }
}
