//! PLY meshes (ASCII, binary little and big endian) → [`MeshData`].
//!
//! Reads vertex positions (`x y z`), normals (`nx ny nz`) and texture coordinates
//! (`u v`, `s t`, `texture_u texture_v`, `texture_s texture_t`), and faces from a list
//! property `vertex_indices` (or `vertex_index`): triangles as they are, quads and larger
//! polygons as fans. Other elements and properties are skipped. The body is decoded in
//! place from one byte buffer, with no allocation per value. It must not validate index
//! ranges (the caller validates every mesh the same way) or know about scene files.

use std::path::Path;

use glam::{Vec2, Vec3};

use crate::description::MeshData;

/// Reads the PLY file at `path` (decompressed when its name ends in `.gz`, to at most
/// `max_gunzipped` bytes).
/// A PLY file as pbrt-v4 reads it: its triangles (larger polygons as fans) and,
/// apart, its quads as bilinear patches (p00, p10, p01, p11: a quad's corners 0, 1, 3,
/// 2), both over the same vertices.
pub(crate) fn read_ply(path: &Path, max_gunzipped: u64) -> Result<(MeshData, Vec<u32>), String> {
    let bytes = super::gz::read(path, max_gunzipped)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut quads = Vec::new();
    let mesh = parse(&bytes, Some(&mut quads))?;
    Ok((mesh, quads))
}

/// A PLY file's mesh with every face as triangles (quads split in two).
pub(crate) fn parse_ply(bytes: &[u8]) -> Result<MeshData, String> {
    parse(bytes, None)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Format {
    Ascii,
    LittleEndian,
    BigEndian,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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

impl Scalar {
    fn parse(name: &str) -> Option<Self> {
        Some(match name {
            "char" | "int8" => Scalar::I8,
            "uchar" | "uint8" => Scalar::U8,
            "short" | "int16" => Scalar::I16,
            "ushort" | "uint16" => Scalar::U16,
            "int" | "int32" => Scalar::I32,
            "uint" | "uint32" => Scalar::U32,
            "float" | "float32" => Scalar::F32,
            "double" | "float64" => Scalar::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Scalar::I8 | Scalar::U8 => 1,
            Scalar::I16 | Scalar::U16 => 2,
            Scalar::I32 | Scalar::U32 | Scalar::F32 => 4,
            Scalar::F64 => 8,
        }
    }
}

/// Where a vertex property's value goes (the discriminants index a record's values).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Slot {
    X = 0,
    Y,
    Z,
    Nx,
    Ny,
    Nz,
    U,
    V,
    Skip,
}

#[derive(Clone, Debug)]
enum Property {
    Scalar {
        ty: Scalar,
        name: String,
    },
    List {
        count: Scalar,
        item: Scalar,
        name: String,
    },
}

#[derive(Clone, Debug)]
struct Element {
    name: String,
    count: usize,
    props: Vec<Property>,
}

struct Header {
    format: Format,
    elements: Vec<Element>,
    body_start: usize,
}

fn parse_header(bytes: &[u8]) -> Result<Header, String> {
    let mut pos = 0;
    let mut next_line = || -> Option<(usize, &str)> {
        if pos >= bytes.len() {
            return None;
        }
        let start = pos;
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| pos + i);
        pos = (end + 1).min(bytes.len());
        let line = std::str::from_utf8(&bytes[start..end]).unwrap_or("\u{fffd}");
        Some((pos, line.trim_end_matches('\r')))
    };
    match next_line() {
        Some((_, "ply")) => {}
        _ => return Err("not a PLY file (the first line is not \"ply\")".into()),
    }
    let mut format = None;
    let mut elements: Vec<Element> = Vec::new();
    let mut line_no = 1;
    loop {
        line_no += 1;
        let Some((after, line)) = next_line() else {
            return Err("the header has no end_header".into());
        };
        let words: Vec<&str> = line.split_whitespace().collect();
        let bad = |what: &str| format!("header line {line_no}: {what}: \"{line}\"");
        match words.as_slice() {
            [] => {}
            ["comment", ..] | ["obj_info", ..] => {}
            ["format", f, _version] => {
                format = Some(match *f {
                    "ascii" => Format::Ascii,
                    "binary_little_endian" => Format::LittleEndian,
                    "binary_big_endian" => Format::BigEndian,
                    _ => return Err(bad("unknown format")),
                });
            }
            ["element", name, count] => {
                let count = count.parse().map_err(|_| bad("bad element count"))?;
                elements.push(Element {
                    name: name.to_string(),
                    count,
                    props: Vec::new(),
                });
            }
            ["property", "list", count, item, name] => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before any element"))?;
                let count = Scalar::parse(count).ok_or_else(|| bad("unknown list count type"))?;
                let item = Scalar::parse(item).ok_or_else(|| bad("unknown list item type"))?;
                el.props.push(Property::List {
                    count,
                    item,
                    name: name.to_string(),
                });
            }
            ["property", ty, name] => {
                let el = elements
                    .last_mut()
                    .ok_or_else(|| bad("property before any element"))?;
                let ty = Scalar::parse(ty).ok_or_else(|| bad("unknown property type"))?;
                el.props.push(Property::Scalar {
                    ty,
                    name: name.to_string(),
                });
            }
            ["end_header"] => {
                let format = format.ok_or("the header has no format line")?;
                return Ok(Header {
                    format,
                    elements,
                    body_start: after,
                });
            }
            _ => return Err(bad("unrecognised header line")),
        }
    }
}

/// Decodes values from the body, binary or ASCII.
enum Body<'a> {
    Binary {
        bytes: &'a [u8],
        pos: usize,
        big_endian: bool,
    },
    Ascii {
        bytes: &'a [u8],
        pos: usize,
    },
}

impl Body<'_> {
    #[inline]
    fn read(&mut self, ty: Scalar) -> Result<f64, String> {
        match self {
            Body::Binary {
                bytes,
                pos,
                big_endian,
            } => {
                let n = ty.size();
                let Some(b) = bytes.get(*pos..*pos + n) else {
                    return Err("the data ends early".into());
                };
                *pos += n;
                Ok(decode(b, ty, *big_endian))
            }
            Body::Ascii { bytes, pos } => {
                while *pos < bytes.len() && bytes[*pos].is_ascii_whitespace() {
                    *pos += 1;
                }
                let start = *pos;
                while *pos < bytes.len() && !bytes[*pos].is_ascii_whitespace() {
                    *pos += 1;
                }
                if start == *pos {
                    return Err("the data ends early".into());
                }
                let word = std::str::from_utf8(&bytes[start..*pos]).unwrap_or("");
                word.parse::<f64>()
                    .map_err(|_| format!("'{word}' is not a number"))
            }
        }
    }

    fn read_index(&mut self, ty: Scalar) -> Result<u32, String> {
        let v = self.read(ty)?;
        if v < 0.0 || v.fract() != 0.0 || v > u32::MAX as f64 {
            return Err(format!("bad vertex index {v}"));
        }
        Ok(v as u32)
    }
}

/// The value of one binary scalar; `b` is exactly `ty.size()` bytes.
#[inline]
fn decode(b: &[u8], ty: Scalar, big_endian: bool) -> f64 {
    macro_rules! num {
        ($t:ty) => {{
            let arr = b.try_into().expect("callers pass ty.size() bytes");
            (if big_endian {
                <$t>::from_be_bytes(arr)
            } else {
                <$t>::from_le_bytes(arr)
            }) as f64
        }};
    }
    match ty {
        Scalar::I8 => b[0] as i8 as f64,
        Scalar::U8 => b[0] as f64,
        Scalar::I16 => num!(i16),
        Scalar::U16 => num!(u16),
        Scalar::I32 => num!(i32),
        Scalar::U32 => num!(u32),
        Scalar::F32 => num!(f32),
        Scalar::F64 => num!(f64),
    }
}

/// Parses a whole PLY file held in memory.
/// The mesh; with `quads`, four-sided faces go there as patches instead.
fn parse(bytes: &[u8], mut quads: Option<&mut Vec<u32>>) -> Result<MeshData, String> {
    let header = parse_header(bytes)?;
    let mut body = match header.format {
        Format::Ascii => Body::Ascii {
            bytes,
            pos: header.body_start,
        },
        f => Body::Binary {
            bytes,
            pos: header.body_start,
            big_endian: f == Format::BigEndian,
        },
    };
    let mut mesh = MeshData::default();
    let mut saw_vertices = false;
    let mut saw_faces = false;
    for el in &header.elements {
        // Every record takes at least one byte, so a larger count is a corrupt header
        // (and must not become a huge allocation).
        if el.count > bytes.len() && !el.props.is_empty() {
            return Err(format!(
                "element {} claims {} records, more than the file holds",
                el.name, el.count
            ));
        }
        match el.name.as_str() {
            "vertex" => {
                read_vertices(el, &mut body, &mut mesh)
                    .map_err(|e| format!("vertex element: {e}"))?;
                saw_vertices = true;
            }
            "face" => {
                read_faces(el, &mut body, &mut mesh, quads.as_deref_mut())
                    .map_err(|e| format!("face element: {e}"))?;
                saw_faces = true;
            }
            _ => skip_element(el, &mut body).map_err(|e| format!("{} element: {e}", el.name))?,
        }
    }
    if !saw_vertices {
        return Err("no vertex element".into());
    }
    if !saw_faces {
        return Err("no face element".into());
    }
    Ok(mesh)
}

fn read_vertices(el: &Element, body: &mut Body<'_>, mesh: &mut MeshData) -> Result<(), String> {
    let mut slots = Vec::with_capacity(el.props.len());
    for p in &el.props {
        match p {
            Property::Scalar { ty, name } => {
                let slot = match name.as_str() {
                    "x" => Slot::X,
                    "y" => Slot::Y,
                    "z" => Slot::Z,
                    "nx" => Slot::Nx,
                    "ny" => Slot::Ny,
                    "nz" => Slot::Nz,
                    "u" | "s" | "texture_u" | "texture_s" => Slot::U,
                    "v" | "t" | "texture_v" | "texture_t" => Slot::V,
                    _ => Slot::Skip,
                };
                slots.push((*ty, slot));
            }
            Property::List { name, .. } => {
                return Err(format!("unexpected list property \"{name}\""));
            }
        }
    }
    let has = |s: Slot| slots.iter().any(|&(_, x)| x == s);
    if !(has(Slot::X) && has(Slot::Y) && has(Slot::Z)) {
        return Err("vertices need x, y and z".into());
    }
    let normals = has(Slot::Nx) && has(Slot::Ny) && has(Slot::Nz);
    let uvs = has(Slot::U) && has(Slot::V);
    mesh.positions.reserve_exact(el.count);
    if normals {
        mesh.normals.reserve_exact(el.count);
    }
    if uvs {
        mesh.uvs.reserve_exact(el.count);
    }
    if let Body::Binary {
        bytes,
        pos,
        big_endian,
    } = body
    {
        // Fixed-size records: take them all at once and decode each at known offsets.
        let stride: usize = slots.iter().map(|(t, _)| t.size()).sum();
        let len = stride.checked_mul(el.count).ok_or("too many vertices")?;
        let data = bytes.get(*pos..*pos + len).ok_or("the data ends early")?;
        *pos += len;
        let mut fields = Vec::with_capacity(slots.len());
        let mut offset = 0;
        for &(ty, slot) in &slots {
            if slot != Slot::Skip {
                fields.push((offset, ty, slot as usize));
            }
            offset += ty.size();
        }
        for record in data.chunks_exact(stride) {
            let mut v = [0f32; Slot::Skip as usize];
            for &(off, ty, slot) in &fields {
                v[slot] = decode(&record[off..off + ty.size()], ty, *big_endian) as f32;
            }
            mesh.positions.push(Vec3::new(v[0], v[1], v[2]));
            if normals {
                mesh.normals.push(Vec3::new(v[3], v[4], v[5]));
            }
            if uvs {
                mesh.uvs.push(Vec2::new(v[6], v[7]));
            }
        }
        return Ok(());
    }
    for _ in 0..el.count {
        let (mut p, mut n, mut uv) = (Vec3::ZERO, Vec3::ZERO, Vec2::ZERO);
        for &(ty, slot) in &slots {
            let v = body.read(ty)? as f32;
            match slot {
                Slot::X => p.x = v,
                Slot::Y => p.y = v,
                Slot::Z => p.z = v,
                Slot::Nx => n.x = v,
                Slot::Ny => n.y = v,
                Slot::Nz => n.z = v,
                Slot::U => uv.x = v,
                Slot::V => uv.y = v,
                Slot::Skip => {}
            }
        }
        mesh.positions.push(p);
        if normals {
            mesh.normals.push(n);
        }
        if uvs {
            mesh.uvs.push(uv);
        }
    }
    Ok(())
}

fn read_faces(
    el: &Element,
    body: &mut Body<'_>,
    mesh: &mut MeshData,
    mut quads: Option<&mut Vec<u32>>,
) -> Result<(), String> {
    let is_indices = |p: &Property| matches!(p, Property::List { name, .. } if name == "vertex_indices" || name == "vertex_index");
    if !el.props.iter().any(is_indices) {
        return Err("faces need a vertex_indices list".into());
    }
    mesh.indices.reserve(el.count * 3);
    if let (
        [Property::List { count, item, .. }],
        Body::Binary {
            bytes,
            pos,
            big_endian,
        },
    ) = (el.props.as_slice(), &mut *body)
    {
        // The common layout (only the index list): decode straight from the bytes.
        let (count, item, be) = (*count, *item, *big_endian);
        let (cs, is) = (count.size(), item.size());
        let mut p = *pos;
        for face in 0..el.count {
            let c = bytes.get(p..p + cs).ok_or("the data ends early")?;
            let n = decode(c, count, be) as usize;
            p += cs;
            let idx = bytes.get(p..p + n * is).ok_or("the data ends early")?;
            p += n * is;
            if n < 3 {
                return Err(format!("face {face} has {n} vertices"));
            }
            let at = |k: usize| -> Result<u32, String> {
                let v = decode(&idx[k * is..(k + 1) * is], item, be);
                if v < 0.0 || v > u32::MAX as f64 {
                    return Err(format!("bad vertex index {v} in face {face}"));
                }
                Ok(v as u32)
            };
            if n == 4
                && let Some(q) = quads.as_deref_mut()
            {
                q.extend_from_slice(&[at(0)?, at(1)?, at(3)?, at(2)?]);
                continue;
            }
            let v0 = at(0)?;
            for k in 2..n {
                mesh.indices.extend_from_slice(&[v0, at(k - 1)?, at(k)?]);
            }
        }
        *pos = p;
        return Ok(());
    }
    for face in 0..el.count {
        for p in &el.props {
            match p {
                Property::List { count, item, .. } if is_indices(p) => {
                    let n = body.read_index(*count)? as usize;
                    if n < 3 {
                        return Err(format!("face {face} has {n} vertices"));
                    }
                    let v0 = body.read_index(*item)?;
                    let mut prev = body.read_index(*item)?;
                    if n == 4
                        && let Some(q) = quads.as_deref_mut()
                    {
                        let (v2, v3) = (body.read_index(*item)?, body.read_index(*item)?);
                        q.extend_from_slice(&[v0, prev, v3, v2]);
                        continue;
                    }
                    for _ in 2..n {
                        let v = body.read_index(*item)?;
                        mesh.indices.extend_from_slice(&[v0, prev, v]);
                        prev = v;
                    }
                }
                Property::List { count, item, .. } => skip_list(body, *count, *item)?,
                Property::Scalar { ty, .. } => {
                    body.read(*ty)?;
                }
            }
        }
    }
    Ok(())
}

fn skip_list(body: &mut Body<'_>, count: Scalar, item: Scalar) -> Result<(), String> {
    let n = body.read_index(count)?;
    for _ in 0..n {
        body.read(item)?;
    }
    Ok(())
}

fn skip_element(el: &Element, body: &mut Body<'_>) -> Result<(), String> {
    for _ in 0..el.count {
        for p in &el.props {
            match p {
                Property::Scalar { ty, .. } => {
                    body.read(*ty)?;
                }
                Property::List { count, item, .. } => skip_list(body, *count, *item)?,
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const ASCII_QUAD: &str = "ply\nformat ascii 1.0\ncomment a unit quad\nelement vertex 4\n\
        property float x\nproperty float y\nproperty float z\nproperty float s\nproperty float t\n\
        element face 1\nproperty list uchar int vertex_indices\nend_header\n\
        0 0 0 0 0\n1 0 0 1 0\n1 1 0 1 1\n0 1 0 0 1\n4 0 1 2 3\n";

    #[test]
    fn ascii_quad_is_split_into_two_triangles() {
        let m = parse_ply(ASCII_QUAD.as_bytes()).unwrap();
        assert_eq!(m.positions.len(), 4);
        assert_eq!(m.indices, vec![0, 1, 2, 0, 2, 3]);
        assert_eq!(m.uvs[2], Vec2::new(1.0, 1.0));
        assert!(m.normals.is_empty());
    }

    fn binary(big_endian: bool) -> Vec<u8> {
        let fmt = if big_endian {
            "binary_big_endian"
        } else {
            "binary_little_endian"
        };
        let mut b = format!(
            "ply\nformat {fmt} 1.0\nelement vertex 5\nproperty float x\nproperty float y\n\
             property float z\nproperty float nx\nproperty float ny\nproperty float nz\n\
             property uchar red\nelement face 2\nproperty list uchar uint vertex_index\n\
             property int flags\nend_header\n"
        )
        .into_bytes();
        let f = |b: &mut Vec<u8>, x: f32| {
            b.extend(if big_endian {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            })
        };
        let u = |b: &mut Vec<u8>, x: u32| {
            b.extend(if big_endian {
                x.to_be_bytes()
            } else {
                x.to_le_bytes()
            })
        };
        for i in 0..5 {
            for x in [i as f32, 2.0 * i as f32, -1.0, 0.0, 0.0, 1.0] {
                f(&mut b, x);
            }
            b.push(255);
        }
        // A quad, then a pentagon (fan of three triangles).
        b.push(4);
        for i in [0, 1, 2, 3] {
            u(&mut b, i);
        }
        u(&mut b, 7);
        b.push(5);
        for i in [0, 1, 2, 3, 4] {
            u(&mut b, i);
        }
        u(&mut b, 7);
        b
    }

    #[test]
    fn binary_little_and_big_endian_agree() {
        for be in [false, true] {
            let m = parse_ply(&binary(be)).unwrap();
            assert_eq!(
                m.positions[3],
                Vec3::new(3.0, 6.0, -1.0),
                "big endian: {be}"
            );
            assert_eq!(m.normals.len(), 5);
            assert_eq!(m.normals[4], Vec3::Z);
            assert_eq!(m.indices, vec![0, 1, 2, 0, 2, 3, 0, 1, 2, 0, 2, 3, 0, 3, 4]);
        }
    }

    #[test]
    fn quads_become_patches_in_pbrt_v4_corner_order() {
        for (bytes, ascii) in [
            (ASCII_QUAD.as_bytes().to_vec(), true),
            (binary(false), false),
        ] {
            let mut quads = Vec::new();
            let m = parse(&bytes, Some(&mut quads)).unwrap();
            assert_eq!(quads, vec![0, 1, 3, 2], "ascii: {ascii}");
            // The pentagon of the binary file stays a fan of triangles.
            let tris: Vec<u32> = if ascii {
                vec![]
            } else {
                vec![0, 1, 2, 0, 2, 3, 0, 3, 4]
            };
            assert_eq!(m.indices, tris);
        }
    }

    #[test]
    fn truncated_binary_is_an_error() {
        let mut b = binary(false);
        b.truncate(b.len() - 3);
        let err = parse_ply(&b).unwrap_err();
        assert!(err.contains("ends early"), "{err}");
    }

    #[test]
    fn not_a_ply_is_an_error() {
        assert!(parse_ply(b"OFF\n").is_err());
        assert!(parse_ply(b"ply\nformat ascii 1.0\nelement vertex 1\n").is_err());
    }
}
