//! PLY point clouds: written as binary little-endian with any per-point attributes (Open3D,
//! MeshLab and CloudCompare read it); read from ASCII or binary PLY, so users can bring their own.

use std::fmt::Write as _;

/// One per-vertex attribute column.
#[derive(Debug, Clone, PartialEq)]
pub enum Column {
    F32(Vec<f32>),
    U8(Vec<u8>),
    I32(Vec<i32>),
}

impl Column {
    fn len(&self) -> usize {
        match self {
            Column::F32(v) => v.len(),
            Column::U8(v) => v.len(),
            Column::I32(v) => v.len(),
        }
    }

    fn type_name(&self) -> &'static str {
        match self {
            Column::F32(_) => "float",
            Column::U8(_) => "uchar",
            Column::I32(_) => "int",
        }
    }
}

/// Vertices with positions and named attribute columns (`red`/`green`/`blue` for colour).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PlyCloud {
    pub positions: Vec<[f32; 3]>,
    pub columns: Vec<(String, Column)>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlyError {
    #[error("not a PLY file: {0}")]
    Header(String),
    #[error("PLY data is truncated: expected {expected} vertices, read {read}")]
    Truncated { expected: usize, read: usize },
    #[error("PLY attribute `{name}` has {len} values for {points} points")]
    Length { name: String, len: usize, points: usize },
    #[error("PLY value: {0}")]
    Value(String),
}

impl PlyCloud {
    pub fn column(&self, name: &str) -> Option<&Column> {
        self.columns.iter().find(|(n, _)| n == name).map(|(_, c)| c)
    }

    /// Adds RGB colour columns.
    pub fn with_colors(mut self, colors: &[[u8; 3]]) -> Self {
        for (a, name) in ["red", "green", "blue"].iter().enumerate() {
            self.columns.push((name.to_string(), Column::U8(colors.iter().map(|c| c[a]).collect())));
        }
        self
    }

    pub fn colors(&self) -> Option<Vec<[u8; 3]>> {
        match (self.column("red")?, self.column("green")?, self.column("blue")?) {
            (Column::U8(r), Column::U8(g), Column::U8(b)) => Some(r.iter().zip(g).zip(b).map(|((r, g), b)| [*r, *g, *b]).collect()),
            _ => None,
        }
    }

    pub fn to_binary(&self) -> Result<Vec<u8>, PlyError> {
        let n = self.positions.len();
        for (name, c) in &self.columns {
            if c.len() != n {
                return Err(PlyError::Length { name: name.clone(), len: c.len(), points: n });
            }
        }
        let mut header = String::from("ply\nformat binary_little_endian 1.0\ncomment written by n2p\n");
        let _ = writeln!(header, "element vertex {n}");
        header.push_str("property float x\nproperty float y\nproperty float z\n");
        for (name, c) in &self.columns {
            let _ = writeln!(header, "property {} {name}", c.type_name());
        }
        header.push_str("end_header\n");
        let mut out = header.into_bytes();
        for i in 0..n {
            for v in self.positions[i] {
                out.extend_from_slice(&v.to_le_bytes());
            }
            for (_, c) in &self.columns {
                match c {
                    Column::F32(v) => out.extend_from_slice(&v[i].to_le_bytes()),
                    Column::U8(v) => out.push(v[i]),
                    Column::I32(v) => out.extend_from_slice(&v[i].to_le_bytes()),
                }
            }
        }
        Ok(out)
    }

    /// Reads the `vertex` element of an ASCII, binary little- or big-endian PLY; other elements
    /// (faces) are skipped. `x`, `y`, `z` become positions; other scalar properties become columns
    /// (floats as F32, 8-bit unsigned as U8, other integers as I32).
    pub fn read(bytes: &[u8]) -> Result<Self, PlyError> {
        let end = find(bytes, b"end_header").ok_or_else(|| PlyError::Header("no end_header".into()))?;
        let header_end = bytes[end..]
            .iter()
            .position(|b| *b == b'\n')
            .map(|p| end + p + 1)
            .ok_or_else(|| PlyError::Header("no newline after end_header".into()))?;
        let header = std::str::from_utf8(&bytes[..header_end]).map_err(|_| PlyError::Header("header is not text".into()))?;
        let mut lines = header.lines();
        if lines.next().map(str::trim) != Some("ply") {
            return Err(PlyError::Header("does not start with `ply`".into()));
        }
        let mut format = None;
        let mut elements: Vec<Element> = Vec::new();
        for line in lines {
            let words: Vec<&str> = line.split_whitespace().collect();
            match words.as_slice() {
                ["format", f, _] => format = Some(f.to_string()),
                ["element", name, count] => elements.push(Element {
                    name: name.to_string(),
                    count: count.parse().map_err(|_| PlyError::Header(format!("bad element count `{count}`")))?,
                    props: Vec::new(),
                }),
                ["property", "list", count_ty, item_ty, name] => {
                    let e = elements.last_mut().ok_or_else(|| PlyError::Header("property before element".into()))?;
                    e.props.push(Prop { name: name.to_string(), ty: scalar(item_ty)?, list: Some(scalar(count_ty)?) });
                }
                ["property", ty, name] => {
                    let e = elements.last_mut().ok_or_else(|| PlyError::Header("property before element".into()))?;
                    e.props.push(Prop { name: name.to_string(), ty: scalar(ty)?, list: None });
                }
                _ => {}
            }
        }
        let format = format.ok_or_else(|| PlyError::Header("no format line".into()))?;
        let mut data = Data { bytes: &bytes[header_end..], pos: 0, ascii_tokens: None, big_endian: false };
        match format.as_str() {
            "ascii" => {
                let text = std::str::from_utf8(data.bytes).map_err(|_| PlyError::Value("ASCII body is not text".into()))?;
                data.ascii_tokens = Some(text.split_whitespace().collect::<Vec<_>>().into_iter());
            }
            "binary_little_endian" => {}
            "binary_big_endian" => data.big_endian = true,
            other => return Err(PlyError::Header(format!("unknown format `{other}`"))),
        }
        let mut out = PlyCloud::default();
        for e in &elements {
            let is_vertex = e.name == "vertex";
            let mut cols: Vec<Vec<f64>> = vec![Vec::new(); e.props.len()];
            for read in 0..e.count {
                for (k, p) in e.props.iter().enumerate() {
                    let Some(v) = (match p.list {
                        Some(count_ty) => {
                            let n = data.value(count_ty).ok_or(PlyError::Truncated { expected: e.count, read })? as usize;
                            for _ in 0..n {
                                data.value(p.ty).ok_or(PlyError::Truncated { expected: e.count, read })?;
                            }
                            Some(n as f64)
                        }
                        None => data.value(p.ty),
                    }) else {
                        return Err(PlyError::Truncated { expected: e.count, read });
                    };
                    if is_vertex {
                        cols[k].push(v);
                    }
                }
            }
            if !is_vertex {
                continue;
            }
            let idx = |n: &str| e.props.iter().position(|p| p.name == n);
            let (Some(x), Some(y), Some(z)) = (idx("x"), idx("y"), idx("z")) else {
                return Err(PlyError::Header("vertices have no x, y, z".into()));
            };
            out.positions = (0..e.count).map(|i| [cols[x][i] as f32, cols[y][i] as f32, cols[z][i] as f32]).collect();
            for (k, p) in e.props.iter().enumerate() {
                if k == x || k == y || k == z || p.list.is_some() {
                    continue;
                }
                let c = std::mem::take(&mut cols[k]);
                let column = match p.ty {
                    Scalar::F32 | Scalar::F64 => Column::F32(c.into_iter().map(|v| v as f32).collect()),
                    Scalar::U8 => Column::U8(c.into_iter().map(|v| v as u8).collect()),
                    _ => Column::I32(c.into_iter().map(|v| v as i32).collect()),
                };
                out.columns.push((p.name.clone(), column));
            }
        }
        Ok(out)
    }
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Scalar {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

fn scalar(t: &str) -> Result<Scalar, PlyError> {
    Ok(match t {
        "char" | "int8" => Scalar::I8,
        "uchar" | "uint8" => Scalar::U8,
        "short" | "int16" => Scalar::I16,
        "ushort" | "uint16" => Scalar::U16,
        "int" | "int32" => Scalar::I32,
        "uint" | "uint32" => Scalar::U32,
        "float" | "float32" => Scalar::F32,
        "double" | "float64" => Scalar::F64,
        other => return Err(PlyError::Header(format!("unknown property type `{other}`"))),
    })
}

struct Element {
    name: String,
    count: usize,
    props: Vec<Prop>,
}

struct Prop {
    name: String,
    ty: Scalar,
    list: Option<Scalar>,
}

struct Data<'a> {
    bytes: &'a [u8],
    pos: usize,
    ascii_tokens: Option<std::vec::IntoIter<&'a str>>,
    big_endian: bool,
}

impl Data<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let s: [u8; N] = self.bytes.get(self.pos..self.pos + N)?.try_into().ok()?;
        self.pos += N;
        Some(if self.big_endian {
            let mut r = s;
            r.reverse();
            r
        } else {
            s
        })
    }

    fn value(&mut self, t: Scalar) -> Option<f64> {
        if let Some(tokens) = &mut self.ascii_tokens {
            return tokens.next()?.parse().ok();
        }
        Some(match t {
            Scalar::I8 => i8::from_le_bytes(self.take()?) as f64,
            Scalar::U8 => u8::from_le_bytes(self.take()?) as f64,
            Scalar::I16 => i16::from_le_bytes(self.take()?) as f64,
            Scalar::U16 => u16::from_le_bytes(self.take()?) as f64,
            Scalar::I32 => i32::from_le_bytes(self.take()?) as f64,
            Scalar::U32 => u32::from_le_bytes(self.take()?) as f64,
            Scalar::F32 => f32::from_le_bytes(self.take()?) as f64,
            Scalar::F64 => f64::from_le_bytes(self.take()?),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> PlyCloud {
        PlyCloud {
            positions: vec![[0.0, 1.0, 2.0], [-1.5, 0.25, 1e-3]],
            columns: vec![("density_low".into(), Column::F32(vec![600.0, 7800.0])), ("material".into(), Column::I32(vec![0, 3]))],
        }
        .with_colors(&[[255, 0, 10], [1, 2, 3]])
    }

    #[test]
    fn binary_round_trips_every_attribute() {
        let c = sample();
        let bytes = c.to_binary().expect("write");
        assert!(bytes.starts_with(b"ply\nformat binary_little_endian 1.0\n"));
        assert_eq!(PlyCloud::read(&bytes).expect("read"), c);
        assert_eq!(PlyCloud::read(&bytes).expect("read").colors(), Some(vec![[255, 0, 10], [1, 2, 3]]));
    }

    #[test]
    fn reads_ascii_with_doubles_and_faces() {
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n0 1 0 0 0 255\n3 0 1 2\n";
        let c = PlyCloud::read(text.as_bytes()).expect("read");
        assert_eq!(c.positions, vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        assert_eq!(c.colors(), Some(vec![[255, 0, 0], [0, 255, 0], [0, 0, 255]]));
    }

    #[test]
    fn rejects_truncated_and_malformed_files() {
        let bytes = sample().to_binary().expect("write");
        assert!(matches!(PlyCloud::read(&bytes[..bytes.len() - 3]), Err(PlyError::Truncated { .. })));
        assert!(PlyCloud::read(b"not a ply").is_err());
        let bad = PlyCloud { positions: vec![[0.0; 3]], columns: vec![("a".into(), Column::F32(vec![]))] };
        assert!(matches!(bad.to_binary(), Err(PlyError::Length { .. })));
    }
}
