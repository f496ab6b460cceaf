//! A RON reader that keeps the byte span of every value, so semantic errors can point at the
//! exact parameter, reference or id. `ron` itself checks the syntax first (see `parse_graph`);
//! this reader accepts the RON that graph files use: named and anonymous structs and tuples,
//! lists, maps, strings (with escapes and raw strings), chars, numbers, booleans, identifiers,
//! `Some(..)`/`None`, and line and block comments.

use std::ops::Range;

pub type Span = Range<usize>;

/// The entries of a RON map, in file order.
pub type MapEntries = Vec<(Spanned<RonValue>, Spanned<RonValue>)>;

#[derive(Debug, Clone, PartialEq)]
pub struct Spanned<T> {
    pub value: T,
    pub span: Span,
}

impl<T> Spanned<T> {
    pub fn new(value: T, span: Span) -> Self {
        Self { value, span }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum RonValue {
    Bool(bool),
    Int(i128),
    Float(f64),
    Str(String),
    Char(char),
    /// A bare identifier: an enum variant without data, or `None`.
    Ident(String),
    /// `Name(a, b)` or `(a, b)`; `()` is an anonymous empty tuple.
    Tuple(Option<Spanned<String>>, Vec<Spanned<RonValue>>),
    /// `Name(key: value, ..)` or `(key: value, ..)`.
    Struct(Option<Spanned<String>>, Vec<(Spanned<String>, Spanned<RonValue>)>),
    List(Vec<Spanned<RonValue>>),
    Map(MapEntries),
}

impl RonValue {
    /// What a user would call this value in an error message.
    pub fn describe(&self) -> &'static str {
        match self {
            RonValue::Bool(_) => "a boolean",
            RonValue::Int(_) => "an integer",
            RonValue::Float(_) => "a float",
            RonValue::Str(_) => "a string",
            RonValue::Char(_) => "a char",
            RonValue::Ident(_) => "an identifier",
            RonValue::Tuple(..) => "a tuple",
            RonValue::Struct(..) => "a struct",
            RonValue::List(_) => "a list",
            RonValue::Map(_) => "a map",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SyntaxError {
    pub message: String,
    pub span: Span,
}

pub fn parse(text: &str) -> Result<Spanned<RonValue>, SyntaxError> {
    let mut p = Parser { s: text.as_bytes(), text, pos: 0 };
    p.skip_ws()?;
    // RON files may start with `#![enable(...)]` attributes.
    while p.peek() == Some(b'#') {
        p.skip_attribute()?;
        p.skip_ws()?;
    }
    let v = p.value()?;
    p.skip_ws()?;
    if p.pos < p.s.len() {
        return Err(p.err_here("unexpected text after the value"));
    }
    Ok(v)
}

struct Parser<'a> {
    s: &'a [u8],
    text: &'a str,
    pos: usize,
}

impl<'a> Parser<'a> {
    fn peek(&self) -> Option<u8> {
        self.s.get(self.pos).copied()
    }

    fn err_here(&self, message: impl Into<String>) -> SyntaxError {
        let end = (self.pos + 1).min(self.s.len()).max(self.pos);
        SyntaxError { message: message.into(), span: self.pos..end }
    }

    fn skip_ws(&mut self) -> Result<(), SyntaxError> {
        loop {
            match self.peek() {
                Some(b' ' | b'\t' | b'\n' | b'\r') => self.pos += 1,
                Some(b'/') if self.s.get(self.pos + 1) == Some(&b'/') => {
                    while let Some(c) = self.peek() {
                        if c == b'\n' {
                            break;
                        }
                        self.pos += 1;
                    }
                }
                Some(b'/') if self.s.get(self.pos + 1) == Some(&b'*') => {
                    let start = self.pos;
                    self.pos += 2;
                    let mut depth = 1;
                    while depth > 0 {
                        match (self.peek(), self.s.get(self.pos + 1)) {
                            (None, _) => {
                                return Err(SyntaxError { message: "unterminated block comment".into(), span: start..start + 2 });
                            }
                            (Some(b'*'), Some(b'/')) => {
                                depth -= 1;
                                self.pos += 2;
                            }
                            (Some(b'/'), Some(b'*')) => {
                                depth += 1;
                                self.pos += 2;
                            }
                            _ => self.pos += 1,
                        }
                    }
                }
                _ => return Ok(()),
            }
        }
    }

    fn skip_attribute(&mut self) -> Result<(), SyntaxError> {
        let start = self.pos;
        while let Some(c) = self.peek() {
            self.pos += 1;
            if c == b']' {
                return Ok(());
            }
        }
        Err(SyntaxError { message: "unterminated attribute".into(), span: start..start + 1 })
    }

    fn expect(&mut self, c: u8, what: &str) -> Result<(), SyntaxError> {
        self.skip_ws()?;
        if self.peek() == Some(c) {
            self.pos += 1;
            Ok(())
        } else {
            Err(self.err_here(format!("expected {what}")))
        }
    }

    fn value(&mut self) -> Result<Spanned<RonValue>, SyntaxError> {
        self.skip_ws()?;
        let start = self.pos;
        let Some(c) = self.peek() else {
            return Err(self.err_here("expected a value, found the end of the file"));
        };
        let value = match c {
            b'"' => RonValue::Str(self.string()?),
            b'r' if matches!(self.s.get(self.pos + 1), Some(b'"' | b'#')) => RonValue::Str(self.raw_string()?),
            b'\'' => RonValue::Char(self.char_lit()?),
            b'[' => RonValue::List(self.list()?),
            b'{' => RonValue::Map(self.map()?),
            b'(' => self.paren_body(None)?,
            b'-' | b'+' | b'.' | b'0'..=b'9' => self.number()?,
            c if c == b'_' || c.is_ascii_alphabetic() => {
                let ident = self.ident()?;
                self.skip_ws()?;
                match ident.value.as_str() {
                    "true" => RonValue::Bool(true),
                    "false" => RonValue::Bool(false),
                    "inf" | "NaN" => {
                        return Err(SyntaxError { message: "non-finite numbers are not allowed in graph files".into(), span: ident.span });
                    }
                    _ if self.peek() == Some(b'(') => self.paren_body(Some(ident))?,
                    _ => RonValue::Ident(ident.value),
                }
            }
            _ => {
                return Err(self.err_here(format!("unexpected character `{}`", self.char_at_pos())));
            }
        };
        Ok(Spanned::new(value, start..self.pos))
    }

    fn char_at_pos(&self) -> char {
        self.text[self.pos..].chars().next().unwrap_or(' ')
    }

    fn ident(&mut self) -> Result<Spanned<String>, SyntaxError> {
        let start = self.pos;
        // Raw identifiers `r#name`.
        if self.peek() == Some(b'r') && self.s.get(self.pos + 1) == Some(&b'#') {
            self.pos += 2;
        }
        let name_start = self.pos;
        while let Some(c) = self.peek() {
            if c == b'_' || c.is_ascii_alphanumeric() {
                self.pos += 1;
            } else {
                break;
            }
        }
        if self.pos == name_start {
            return Err(self.err_here("expected an identifier"));
        }
        Ok(Spanned::new(self.text[name_start..self.pos].to_string(), start..self.pos))
    }

    /// After an optional name, at `(`: a struct if the first item is `ident:`, else a tuple.
    fn paren_body(&mut self, name: Option<Spanned<String>>) -> Result<RonValue, SyntaxError> {
        self.expect(b'(', "`(`")?;
        self.skip_ws()?;
        if self.peek() == Some(b')') {
            self.pos += 1;
            return Ok(RonValue::Tuple(name, Vec::new()));
        }
        if self.looks_like_field() {
            let mut fields = Vec::new();
            loop {
                self.skip_ws()?;
                if self.peek() == Some(b')') {
                    self.pos += 1;
                    break;
                }
                let key = self.ident()?;
                self.expect(b':', "`:` after the field name")?;
                let v = self.value()?;
                fields.push((key, v));
                self.skip_ws()?;
                match self.peek() {
                    Some(b',') => self.pos += 1,
                    Some(b')') => {
                        self.pos += 1;
                        break;
                    }
                    _ => return Err(self.err_here("expected `,` or `)`")),
                }
            }
            Ok(RonValue::Struct(name, fields))
        } else {
            let items = self.seq(b')')?;
            Ok(RonValue::Tuple(name, items))
        }
    }

    fn looks_like_field(&self) -> bool {
        let mut i = self.pos;
        if self.s.get(i) == Some(&b'r') && self.s.get(i + 1) == Some(&b'#') {
            i += 2;
        }
        let start = i;
        while let Some(c) = self.s.get(i) {
            if *c == b'_' || c.is_ascii_alphanumeric() {
                i += 1;
            } else {
                break;
            }
        }
        if i == start || self.s[start].is_ascii_digit() {
            return false;
        }
        while let Some(c) = self.s.get(i) {
            if c.is_ascii_whitespace() {
                i += 1;
            } else {
                break;
            }
        }
        self.s.get(i) == Some(&b':') && self.s.get(i + 1) != Some(&b':')
    }

    fn seq(&mut self, close: u8) -> Result<Vec<Spanned<RonValue>>, SyntaxError> {
        let mut items = Vec::new();
        loop {
            self.skip_ws()?;
            if self.peek() == Some(close) {
                self.pos += 1;
                return Ok(items);
            }
            items.push(self.value()?);
            self.skip_ws()?;
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(c) if c == close => {
                    self.pos += 1;
                    return Ok(items);
                }
                _ => return Err(self.err_here(format!("expected `,` or `{}`", close as char))),
            }
        }
    }

    fn list(&mut self) -> Result<Vec<Spanned<RonValue>>, SyntaxError> {
        self.pos += 1;
        self.seq(b']')
    }

    fn map(&mut self) -> Result<MapEntries, SyntaxError> {
        self.pos += 1;
        let mut entries = Vec::new();
        loop {
            self.skip_ws()?;
            if self.peek() == Some(b'}') {
                self.pos += 1;
                return Ok(entries);
            }
            let k = self.value()?;
            self.expect(b':', "`:` after the map key")?;
            let v = self.value()?;
            entries.push((k, v));
            self.skip_ws()?;
            match self.peek() {
                Some(b',') => self.pos += 1,
                Some(b'}') => {
                    self.pos += 1;
                    return Ok(entries);
                }
                _ => return Err(self.err_here("expected `,` or `}`")),
            }
        }
    }

    fn string(&mut self) -> Result<String, SyntaxError> {
        let start = self.pos;
        self.pos += 1;
        let mut out = String::new();
        loop {
            let Some(c) = self.peek() else {
                return Err(SyntaxError { message: "unterminated string".into(), span: start..start + 1 });
            };
            match c {
                b'"' => {
                    self.pos += 1;
                    return Ok(out);
                }
                b'\\' => {
                    self.pos += 1;
                    out.push(self.escape()?);
                }
                _ => {
                    let ch = self.char_at_pos();
                    out.push(ch);
                    self.pos += ch.len_utf8();
                }
            }
        }
    }

    fn escape(&mut self) -> Result<char, SyntaxError> {
        let Some(c) = self.peek() else {
            return Err(self.err_here("unterminated escape"));
        };
        self.pos += 1;
        Ok(match c {
            b'n' => '\n',
            b't' => '\t',
            b'r' => '\r',
            b'0' => '\0',
            b'\\' => '\\',
            b'"' => '"',
            b'\'' => '\'',
            b'u' => {
                self.expect(b'{', "`{` in a unicode escape")?;
                let start = self.pos;
                while self.peek().is_some_and(|c| c.is_ascii_hexdigit()) {
                    self.pos += 1;
                }
                let hex = &self.text[start..self.pos];
                self.expect(b'}', "`}` closing the unicode escape")?;
                u32::from_str_radix(hex, 16)
                    .ok()
                    .and_then(char::from_u32)
                    .ok_or(SyntaxError { message: format!("invalid unicode escape `{hex}`"), span: start..self.pos })?
            }
            _ => {
                return Err(SyntaxError { message: format!("unknown escape `\\{}`", c as char), span: self.pos - 2..self.pos });
            }
        })
    }

    fn raw_string(&mut self) -> Result<String, SyntaxError> {
        let start = self.pos;
        self.pos += 1;
        let mut hashes = 0;
        while self.peek() == Some(b'#') {
            hashes += 1;
            self.pos += 1;
        }
        if self.peek() != Some(b'"') {
            return Err(self.err_here("expected `\"` in a raw string"));
        }
        self.pos += 1;
        let body_start = self.pos;
        let terminator: String = std::iter::once('"').chain(std::iter::repeat_n('#', hashes)).collect();
        match self.text[body_start..].find(&terminator) {
            Some(off) => {
                self.pos = body_start + off + terminator.len();
                Ok(self.text[body_start..body_start + off].to_string())
            }
            None => Err(SyntaxError { message: "unterminated raw string".into(), span: start..start + 1 }),
        }
    }

    fn char_lit(&mut self) -> Result<char, SyntaxError> {
        let start = self.pos;
        self.pos += 1;
        let c = if self.peek() == Some(b'\\') {
            self.pos += 1;
            self.escape()?
        } else {
            let c = self.char_at_pos();
            self.pos += c.len_utf8();
            c
        };
        if self.peek() != Some(b'\'') {
            return Err(SyntaxError { message: "unterminated char".into(), span: start..self.pos });
        }
        self.pos += 1;
        Ok(c)
    }

    fn number(&mut self) -> Result<RonValue, SyntaxError> {
        let start = self.pos;
        if matches!(self.peek(), Some(b'-' | b'+')) {
            self.pos += 1;
        }
        if self.s[self.pos..].starts_with(b"inf") || self.s[self.pos..].starts_with(b"NaN") {
            return Err(SyntaxError { message: "non-finite numbers are not allowed in graph files".into(), span: start..self.pos + 3 });
        }
        let radix = match (self.peek(), self.s.get(self.pos + 1)) {
            (Some(b'0'), Some(b'x')) => 16,
            (Some(b'0'), Some(b'o')) => 8,
            (Some(b'0'), Some(b'b')) => 2,
            _ => 10,
        };
        if radix != 10 {
            self.pos += 2;
            let digits_start = self.pos;
            while self.peek().is_some_and(|c| c.is_ascii_hexdigit() || c == b'_') {
                self.pos += 1;
            }
            let digits: String = self.text[digits_start..self.pos].chars().filter(|c| *c != '_').collect();
            let magnitude = i128::from_str_radix(&digits, radix)
                .map_err(|e| SyntaxError { message: format!("invalid integer: {e}"), span: start..self.pos })?;
            return Ok(RonValue::Int(if self.s[start] == b'-' { -magnitude } else { magnitude }));
        }
        let mut is_float = false;
        while let Some(c) = self.peek() {
            match c {
                b'0'..=b'9' | b'_' => self.pos += 1,
                b'.' => {
                    is_float = true;
                    self.pos += 1;
                }
                b'e' | b'E' => {
                    is_float = true;
                    self.pos += 1;
                    if matches!(self.peek(), Some(b'-' | b'+')) {
                        self.pos += 1;
                    }
                }
                _ => break,
            }
        }
        let text: String = self.text[start..self.pos].chars().filter(|c| *c != '_').collect();
        let span = start..self.pos;
        if is_float {
            let v: f64 = text.parse().map_err(|_| SyntaxError { message: format!("invalid number `{text}`"), span: span.clone() })?;
            if !v.is_finite() {
                return Err(SyntaxError { message: format!("number `{text}` is out of range"), span });
            }
            Ok(RonValue::Float(v))
        } else {
            text.parse::<i128>().map(RonValue::Int).map_err(|_| SyntaxError { message: format!("invalid number `{text}`"), span })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_named_structs_lists_maps_with_spans() {
        let text = r#"Graph(name: "g", nodes: [Node(id: "a")], m: {"k": 1.5}, t: (1, -2), o: Some(x), n: None)"#;
        let v = parse(text).expect("parses");
        let RonValue::Struct(Some(name), fields) = v.value else { panic!("struct") };
        assert_eq!(name.value, "Graph");
        assert_eq!(fields.len(), 6);
        assert_eq!(&text[fields[0].1.span.clone()], "\"g\"");
        let RonValue::List(nodes) = &fields[1].1.value else { panic!("list") };
        assert_eq!(&text[nodes[0].span.clone()], r#"Node(id: "a")"#);
        assert_eq!(
            fields[3].1.value,
            RonValue::Tuple(None, vec![Spanned::new(RonValue::Int(1), 60..61), Spanned::new(RonValue::Int(-2), 63..65),])
        );
        assert!(matches!(&fields[5].1.value, RonValue::Ident(n) if n == "None"));
    }

    #[test]
    fn comments_escapes_raw_strings_and_numbers() {
        let v = parse("// c\n[ /* x /* nested */ */ \"a\\n\\u{e9}\", r#\"q\"\"#, 1_000, 0x1f, 2.5e3, 'c', true ]").expect("parses");
        let RonValue::List(items) = v.value else { panic!() };
        let values: Vec<_> = items.into_iter().map(|s| s.value).collect();
        assert_eq!(
            values,
            vec![
                RonValue::Str("a\né".into()),
                RonValue::Str("q\"".into()),
                RonValue::Int(1000),
                RonValue::Int(31),
                RonValue::Float(2500.0),
                RonValue::Char('c'),
                RonValue::Bool(true),
            ]
        );
    }

    #[test]
    fn reports_where_syntax_breaks() {
        let e = parse("Graph(name: \"g\" nodes: [])").expect_err("missing comma");
        assert_eq!(e.span.start, 16);
        let e = parse("[1, 2").expect_err("unterminated");
        assert_eq!(e.span.start, 5);
        assert!(parse("\"abc").is_err());
        assert!(parse("[inf]").is_err());
    }
}
