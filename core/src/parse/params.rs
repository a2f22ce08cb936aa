//! Typed parameter lists (`"float fov" [ 45 ]`) with "was it used" tracking.
//!
//! Owns reading a parameter list from the token stream and typed access to it. Every
//! lookup marks the parameter used, so that what a directive never read can be reported
//! as a warning naming its file:line:column. It must not apply any directive's defaults
//! or meaning: callers pass their defaults in.

use std::cell::Cell;

use glam::{Vec2, Vec3};

use super::ParseError;
use super::lexer::{FileLoc, Lexer, Token, TokenKind};

/// The values of one parameter; pbrt never mixes kinds within one list.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Values {
    /// Numbers (integers are exact in f64 up to 2^53).
    Nums(Vec<f64>),
    /// Quoted strings.
    Strs(Vec<String>),
    /// `true` / `false` (bare or quoted).
    Bools(Vec<bool>),
}

impl Values {
    fn kind_name(&self) -> &'static str {
        match self {
            Values::Nums(_) => "numbers",
            Values::Strs(_) => "strings",
            Values::Bools(_) => "booleans",
        }
    }
}

/// One `"type name" values` parameter.
#[derive(Clone, Debug)]
pub(crate) struct Param {
    /// The declared type (`float`, `rgb`, `point3`, ...), as written.
    pub(crate) ty: String,
    /// The parameter name.
    pub(crate) name: String,
    /// Its values.
    pub(crate) values: Values,
    /// Where the `"type name"` string starts.
    pub(crate) loc: FileLoc,
    /// Set by every lookup; unset ones become "unused parameter" warnings.
    used: Cell<bool>,
    /// A later parameter of a name given before: never looked up (pbrt-v4 reads the
    /// first), reported as such.
    repeated: bool,
}

impl Param {
    /// "`type name`", for messages.
    pub(crate) fn decl(&self) -> String {
        format!("\"{} {}\"", self.ty, self.name)
    }

    /// An error at this parameter.
    pub(crate) fn error(&self, message: impl std::fmt::Display) -> ParseError {
        self.loc.error(format!("{}: {message}", self.decl()))
    }

    /// The numbers, or an error saying numbers were expected.
    pub(crate) fn nums(&self) -> Result<&[f64], ParseError> {
        match &self.values {
            Values::Nums(v) => Ok(v),
            other => Err(self.error(format!("expected numbers, found {}", other.kind_name()))),
        }
    }

    /// The strings, or an error saying strings were expected.
    pub(crate) fn strs(&self) -> Result<&[String], ParseError> {
        match &self.values {
            Values::Strs(v) => Ok(v),
            other => Err(self.error(format!("expected strings, found {}", other.kind_name()))),
        }
    }

    /// The only string.
    pub(crate) fn one_str(&self) -> Result<&str, ParseError> {
        match self.strs()? {
            [s] => Ok(s),
            v => Err(self.error(format!("expected one string, found {}", v.len()))),
        }
    }

    /// The only number.
    pub(crate) fn one_num(&self) -> Result<f64, ParseError> {
        match self.nums()? {
            [x] => Ok(*x),
            v => Err(self.error(format!("expected one value, found {}", v.len()))),
        }
    }

    /// Exactly `n` numbers.
    pub(crate) fn n_nums<const N: usize>(&self) -> Result<[f32; N], ParseError> {
        let v = self.nums()?;
        if v.len() != N {
            return Err(self.error(format!("expected {N} values, found {}", v.len())));
        }
        Ok(std::array::from_fn(|i| v[i] as f32))
    }

    pub(crate) fn check_type(&self, allowed: &[&str]) -> Result<(), ParseError> {
        if allowed.contains(&self.ty.as_str()) {
            Ok(())
        } else {
            Err(self.error(format!("expected type {}", allowed.join(" or "))))
        }
    }
}

/// Declared types pbrt-v4 knows (plus v3's `color`, `point`, `vector`, `normal3`).
const KNOWN_TYPES: &[&str] = &[
    "integer",
    "float",
    "point2",
    "vector2",
    "point3",
    "vector3",
    "normal",
    "normal3",
    "point",
    "vector",
    "rgb",
    "color",
    "spectrum",
    "blackbody",
    "bool",
    "string",
    "texture",
];

/// The parameters of one directive.
#[derive(Clone, Debug, Default)]
pub(crate) struct ParamList {
    params: Vec<Param>,
}

impl ParamList {
    /// Reads `"type name" value-or-[values]` pairs until the next token is not a string.
    pub(crate) fn parse(lexer: &mut Lexer<'_>) -> Result<Self, ParseError> {
        let mut params: Vec<Param> = Vec::new();
        while let Some(tok) = lexer.peek()? {
            if tok.kind != TokenKind::Str {
                break;
            }
            lexer.next_token()?;
            let loc = lexer.loc(&tok);
            let decl = tok.unescaped();
            let mut words = decl.split_whitespace();
            let (Some(ty), Some(name), None) = (words.next(), words.next(), words.next()) else {
                return Err(loc.error(format!(
                    "expected a parameter declaration \"type name\", found \"{decl}\""
                )));
            };
            if !KNOWN_TYPES.contains(&ty) {
                return Err(loc.error(format!("unknown parameter type \"{ty}\" in \"{decl}\"")));
            }
            let repeated = params.iter().any(|p| p.name == name);
            let values = parse_values(lexer, &decl, &loc)?;
            params.push(Param {
                ty: ty.to_string(),
                name: name.to_string(),
                values,
                loc,
                used: Cell::new(false),
                repeated,
            });
        }
        Ok(Self { params })
    }

    /// The parameter called `name`, marked used.
    pub(crate) fn find(&self, name: &str) -> Option<&Param> {
        let p = self.params.iter().find(|p| p.name == name && !p.repeated)?;
        p.used.set(true);
        Some(p)
    }

    /// Whether a parameter called `name` was given (does not mark it used).
    pub(crate) fn has(&self, name: &str) -> bool {
        self.params.iter().any(|p| p.name == name)
    }

    /// One `float`, or `default`.
    pub(crate) fn float(&self, name: &str, default: f32) -> Result<f32, ParseError> {
        match self.find(name) {
            None => Ok(default),
            Some(p) => {
                p.check_type(&["float"])?;
                Ok(p.one_num()? as f32)
            }
        }
    }

    /// One `integer`, or `default`.
    pub(crate) fn int(&self, name: &str, default: i64) -> Result<i64, ParseError> {
        match self.find(name) {
            None => Ok(default),
            Some(p) => {
                p.check_type(&["integer"])?;
                to_int(p, p.one_num()?)
            }
        }
    }

    /// One `bool`, or `default`.
    pub(crate) fn bool(&self, name: &str, default: bool) -> Result<bool, ParseError> {
        match self.find(name) {
            None => Ok(default),
            Some(p) => {
                p.check_type(&["bool"])?;
                match &p.values {
                    Values::Bools(v) if v.len() == 1 => Ok(v[0]),
                    Values::Bools(v) => {
                        Err(p.error(format!("expected one value, found {}", v.len())))
                    }
                    other => Err(p.error(format!(
                        "expected true or false, found {}",
                        other.kind_name()
                    ))),
                }
            }
        }
    }

    /// One `string`, or `None`.
    pub(crate) fn string(&self, name: &str) -> Result<Option<&str>, ParseError> {
        match self.find(name) {
            None => Ok(None),
            Some(p) => {
                p.check_type(&["string"])?;
                Ok(Some(p.one_str()?))
            }
        }
    }

    /// Several `float`s.
    pub(crate) fn floats(&self, name: &str) -> Result<Option<&[f64]>, ParseError> {
        match self.find(name) {
            None => Ok(None),
            Some(p) => {
                p.check_type(&["float"])?;
                Ok(Some(p.nums()?))
            }
        }
    }

    /// Several `integer`s, as u32 indices.
    pub(crate) fn indices(&self, name: &str) -> Result<Option<Vec<u32>>, ParseError> {
        match self.find(name) {
            None => Ok(None),
            Some(p) => {
                p.check_type(&["integer"])?;
                let mut out = Vec::with_capacity(p.nums()?.len());
                for &x in p.nums()? {
                    let i = to_int(p, x)?;
                    let i = u32::try_from(i)
                        .map_err(|_| p.error(format!("index {i} is out of range")))?;
                    out.push(i);
                }
                Ok(Some(out))
            }
        }
    }

    /// A list of 3-vectors of one of `types`.
    pub(crate) fn vec3s(
        &self,
        name: &str,
        types: &[&str],
    ) -> Result<Option<Vec<Vec3>>, ParseError> {
        match self.find(name) {
            None => Ok(None),
            Some(p) => {
                p.check_type(types)?;
                let v = p.nums()?;
                if !v.len().is_multiple_of(3) {
                    return Err(p.error(format!(
                        "expected a multiple of 3 values, found {}",
                        v.len()
                    )));
                }
                Ok(Some(
                    v.chunks_exact(3)
                        .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
                        .collect(),
                ))
            }
        }
    }

    /// A list of 2-vectors of one of `types`.
    pub(crate) fn vec2s(
        &self,
        name: &str,
        types: &[&str],
    ) -> Result<Option<Vec<Vec2>>, ParseError> {
        match self.find(name) {
            None => Ok(None),
            Some(p) => {
                p.check_type(types)?;
                let v = p.nums()?;
                if !v.len().is_multiple_of(2) {
                    return Err(p.error(format!(
                        "expected a multiple of 2 values, found {}",
                        v.len()
                    )));
                }
                Ok(Some(
                    v.chunks_exact(2)
                        .map(|c| Vec2::new(c[0] as f32, c[1] as f32))
                        .collect(),
                ))
            }
        }
    }

    /// One point (`point3`/`point`), or `default`.
    pub(crate) fn point3(&self, name: &str, default: Vec3) -> Result<Vec3, ParseError> {
        match self.vec3s(name, &["point3", "point"])? {
            None => Ok(default),
            Some(v) if v.len() == 1 => Ok(v[0]),
            Some(v) => {
                let p = self.find(name).expect("just found");
                Err(p.error(format!("expected one point, found {}", v.len())))
            }
        }
    }

    /// Marks every parameter used (for directives whose whole meaning was substituted
    /// and already reported by one warning).
    pub(crate) fn mark_all_used(&self) {
        for p in &self.params {
            p.used.set(true);
        }
    }

    /// One warning per parameter that no lookup touched, and per repeated one.
    pub(crate) fn report_unused(&self, what: &str, warnings: &mut Vec<String>) {
        for p in self.params.iter().filter(|p| !p.used.get()) {
            let message = if p.repeated {
                format!(
                    "parameter {} given again for {what}: the first is used, as pbrt-v4 does",
                    p.decl()
                )
            } else {
                format!("unused parameter {} for {what}", p.decl())
            };
            warnings.push(p.loc.warning(message));
        }
    }
}

fn to_int(p: &Param, x: f64) -> Result<i64, ParseError> {
    if x.fract() != 0.0 || !x.is_finite() {
        return Err(p.error(format!("expected an integer, found {x}")));
    }
    Ok(x as i64)
}

/// Reads one bare value or a bracketed list after the declaration `decl`.
fn parse_values(
    lexer: &mut Lexer<'_>,
    decl: &str,
    decl_loc: &FileLoc,
) -> Result<Values, ParseError> {
    let expected = || format!("expected '[' or a value after \"{decl}\"");
    let Some(tok) = lexer.next_token()? else {
        return Err(lexer
            .end_loc()
            .error(format!("{}, found end of file", expected())));
    };
    match tok.kind {
        TokenKind::Open => {
            let mut values: Option<Values> = None;
            loop {
                let Some(t) = lexer.next_token()? else {
                    return Err(decl_loc.error(format!("unclosed '[' in the values of \"{decl}\"")));
                };
                if t.kind == TokenKind::Close {
                    break;
                }
                if t.kind == TokenKind::Open {
                    return Err(lexer
                        .loc(&t)
                        .error(format!("unexpected '[' in the values of \"{decl}\"")));
                }
                push_value(lexer, &mut values, &t, decl)?;
            }
            Ok(values.unwrap_or(Values::Nums(Vec::new())))
        }
        TokenKind::Close => Err(lexer.loc(&tok).error(format!("{}, found ']'", expected()))),
        TokenKind::Str | TokenKind::Word => {
            let mut values = None;
            if tok.kind == TokenKind::Word && !is_bare_value(&tok) {
                return Err(lexer.loc(&tok).error(format!(
                    "{}, found {}",
                    expected(),
                    tok.describe()
                )));
            }
            push_value(lexer, &mut values, &tok, decl)?;
            Ok(values.expect("pushed one"))
        }
    }
}

/// Whether a bare word is a value (a number or a boolean) rather than the next directive.
fn is_bare_value(tok: &Token<'_>) -> bool {
    tok.text == "true" || tok.text == "false" || tok.text.parse::<f64>().is_ok()
}

fn push_value(
    lexer: &Lexer<'_>,
    values: &mut Option<Values>,
    t: &Token<'_>,
    decl: &str,
) -> Result<(), ParseError> {
    let mismatch = |found: &str| {
        lexer.loc(t).error(format!(
            "mixed value kinds in \"{decl}\": found {found} {}",
            t.describe()
        ))
    };
    match t.kind {
        TokenKind::Str => {
            let s = t.unescaped();
            // pbrt accepts quoted booleans: "bool x" "true".
            if let Some(Values::Bools(v)) = values {
                return match s.as_str() {
                    "true" | "false" => {
                        v.push(s == "true");
                        Ok(())
                    }
                    _ => Err(mismatch("the string")),
                };
            }
            if values.is_none() && decl.starts_with("bool ") && (s == "true" || s == "false") {
                *values = Some(Values::Bools(vec![s == "true"]));
                return Ok(());
            }
            match values.get_or_insert_with(|| Values::Strs(Vec::new())) {
                Values::Strs(v) => v.push(s),
                _ => return Err(mismatch("the string")),
            }
        }
        TokenKind::Word if t.text == "true" || t.text == "false" => {
            match values.get_or_insert_with(|| Values::Bools(Vec::new())) {
                Values::Bools(v) => v.push(t.text == "true"),
                _ => return Err(mismatch("the word")),
            }
        }
        TokenKind::Word => {
            let x: f64 = t.text.parse().map_err(|_| {
                lexer.loc(t).error(format!(
                    "expected a number in \"{decl}\", found {}",
                    t.describe()
                ))
            })?;
            match values.get_or_insert_with(|| Values::Nums(Vec::new())) {
                Values::Nums(v) => v.push(x),
                _ => return Err(mismatch("the number")),
            }
        }
        TokenKind::Open | TokenKind::Close => unreachable!("brackets handled by the caller"),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use std::path::Path;
    use std::sync::Arc;

    use super::*;

    fn parse(src: &str) -> Result<ParamList, ParseError> {
        let mut lexer = Lexer::new(src, Arc::from(Path::new("p.pbrt")));
        ParamList::parse(&mut lexer)
    }

    #[test]
    fn bracketed_and_bare_values() {
        let p = parse("\"float fov\" 45 \"integer n\" [ 1 2 3 ] \"string s\" \"x\"").unwrap();
        assert_eq!(p.float("fov", 90.0).unwrap(), 45.0);
        assert_eq!(p.indices("n").unwrap().unwrap(), vec![1, 2, 3]);
        assert_eq!(p.string("s").unwrap(), Some("x"));
        assert_eq!(p.float("missing", 7.0).unwrap(), 7.0);
    }

    #[test]
    fn bools_bare_or_quoted() {
        let p = parse("\"bool a\" true \"bool b\" [ \"false\" ] \"bool c\" \"true\"").unwrap();
        assert!(p.bool("a", false).unwrap());
        assert!(!p.bool("b", true).unwrap());
        assert!(p.bool("c", false).unwrap());
    }

    #[test]
    fn missing_value_names_the_declaration_and_location() {
        let err = parse("\"float fov\"\nShape").unwrap_err();
        assert_eq!((err.line, err.column), (2, 1));
        assert!(
            err.message
                .contains("expected '[' or a value after \"float fov\""),
            "{err}"
        );
    }

    #[test]
    fn wrong_type_is_an_error() {
        let p = parse("\"integer fov\" 3").unwrap();
        let err = p.float("fov", 1.0).unwrap_err();
        assert!(err.message.contains("expected type float"), "{err}");
    }

    #[test]
    fn non_integer_index_is_an_error() {
        let p = parse("\"integer indices\" [ 0 1.5 2 ]").unwrap();
        assert!(p.indices("indices").is_err());
    }

    #[test]
    fn unused_parameters_are_reported_with_location() {
        let p = parse("\"float used\" 1\n  \"float unused\" 2").unwrap();
        p.float("used", 0.0).unwrap();
        let mut w = Vec::new();
        p.report_unused("Shape \"sphere\"", &mut w);
        assert_eq!(w.len(), 1);
        assert!(
            w[0].starts_with("p.pbrt:2:3: unused parameter \"float unused\""),
            "{}",
            w[0]
        );
    }

    #[test]
    fn a_repeated_parameter_reads_its_first_value_with_a_warning_as_pbrt() {
        // pbrt-v4 renders watercolor/camera-2.pbrt, which gives "focaldistance" twice.
        let p = parse("\"float a\" 1\n\"float a\" 2").unwrap();
        assert_eq!(p.float("a", 0.0).unwrap(), 1.0);
        let mut w = Vec::new();
        p.report_unused("Camera", &mut w);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("p.pbrt:2:1: parameter \"float a\" given again"),
            "{}",
            w[0]
        );
    }
}
