//! VTK XML writers readable by ParaView / VisIt.
//!
//! * [`image_data`]: a 2D uniform grid (`ImageData`, `.vti`) with cell and
//!   point data,
//! * [`poly_points`]: particles as `PolyData` (`.vtp`), one vertex cell per
//!   point,
//! * [`PvdCollection`]: a `.pvd` collection tying files to simulation times.
//!
//! Arrays are written inline with `format="binary"`: each array is one base64
//! stream of a little-endian `UInt64` byte count followed by the little-endian
//! data (`header_type="UInt64"`, `byte_order="LittleEndian"`, file
//! `version="1.0"`). Field values are `Float64`; 2D vectors are written as
//! 3-component arrays with a zero z component. The simulation time goes into
//! the dataset's `FieldData` as a one-value `Float64` array `TIME` (and, with
//! the same value, `TimeValue`, the name VTK's XML readers use to report a
//! time when files are opened as a series without a `.pvd`).
//!
//! The writers return the file contents as bytes; write them with
//! [`crate::output::atomic::write_atomic`] (or any other way).

use base64::engine::general_purpose::STANDARD;
use base64::Engine as _;
use std::collections::HashSet;
use std::fmt::Write as _;

/// The values of one named data array.
#[derive(Debug, Clone, Copy)]
pub enum FieldData<'a> {
    /// One value per cell / point.
    Scalar(&'a [f64]),
    /// A 2D vector per cell / point, given as separate x and y components
    /// (written as a 3-component array with z = 0).
    Vector2(&'a [f64], &'a [f64]),
}

impl FieldData<'_> {
    /// Number of tuples (values, or vectors) if the components agree in
    /// length, otherwise the length of the first component that disagrees
    /// with the expected `n` (used for error reporting).
    fn len_against(&self, n: usize) -> usize {
        match *self {
            FieldData::Scalar(v) => v.len(),
            FieldData::Vector2(x, y) => {
                if x.len() != n {
                    x.len()
                } else {
                    y.len()
                }
            }
        }
    }

    fn components(&self) -> usize {
        match self {
            FieldData::Scalar(_) => 1,
            FieldData::Vector2(..) => 3,
        }
    }
}

/// A data array together with the name shown in ParaView.
#[derive(Debug, Clone, Copy)]
pub struct NamedField<'a> {
    /// Array name (XML-escaped on output; must be non-empty and unique within
    /// its point / cell data group).
    pub name: &'a str,
    /// The values.
    pub data: FieldData<'a>,
}

impl<'a> NamedField<'a> {
    /// A scalar field.
    pub fn scalar(name: &'a str, values: &'a [f64]) -> Self {
        Self {
            name,
            data: FieldData::Scalar(values),
        }
    }

    /// A 2D vector field from its x and y components.
    pub fn vector2(name: &'a str, x: &'a [f64], y: &'a [f64]) -> Self {
        Self {
            name,
            data: FieldData::Vector2(x, y),
        }
    }
}

/// Errors of the VTK writers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VtkError {
    /// An array (or one component of a vector array) has the wrong length.
    #[error("VTK field `{field}`: expected {expected} values, got {actual}")]
    LengthMismatch {
        /// Name of the offending field (`"x"`/`"y"` for particle positions).
        field: String,
        /// Length required by the grid / particle count.
        expected: usize,
        /// Length actually given.
        actual: usize,
    },
    /// Grid spacing is not finite or not strictly positive.
    #[error("VTK image data: spacing must be finite and positive, got [{0}, {1}]")]
    InvalidSpacing(f64, f64),
    /// Grid origin is not finite.
    #[error("VTK image data: origin must be finite, got [{0}, {1}]")]
    InvalidOrigin(f64, f64),
    /// A field name is empty or used twice in the same data group.
    #[error("VTK field name `{0}` is empty or not unique")]
    InvalidName(String),
}

/// Shortest round-trip decimal text of `v`, with an exponent for very large
/// or small magnitudes (parsed fine by VTK's `strtod`-based readers).
fn fmt_f64(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-4..1e15).contains(&a) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Escapes the five XML special characters for use in attribute values.
fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\t' => out.push(' '),
            c => out.push(c),
        }
    }
    out
}

/// Base64 of `UInt64` byte count + little-endian payload, as one stream.
fn encode_binary(payload_len_bytes: usize, write: impl FnOnce(&mut Vec<u8>)) -> String {
    let mut raw = Vec::with_capacity(8 + payload_len_bytes);
    raw.extend_from_slice(&(payload_len_bytes as u64).to_le_bytes());
    write(&mut raw);
    debug_assert_eq!(raw.len(), 8 + payload_len_bytes);
    STANDARD.encode(&raw)
}

fn encode_f64(values: &[f64]) -> String {
    encode_binary(values.len() * 8, |raw| {
        for v in values {
            raw.extend_from_slice(&v.to_le_bytes());
        }
    })
}

fn encode_vec3(x: &[f64], y: &[f64]) -> String {
    encode_binary(x.len() * 24, |raw| {
        for (a, b) in x.iter().zip(y) {
            raw.extend_from_slice(&a.to_le_bytes());
            raw.extend_from_slice(&b.to_le_bytes());
            raw.extend_from_slice(&0.0f64.to_le_bytes());
        }
    })
}

fn encode_i64(values: impl ExactSizeIterator<Item = i64>) -> String {
    let n = values.len();
    encode_binary(n * 8, |raw| {
        for v in values {
            raw.extend_from_slice(&v.to_le_bytes());
        }
    })
}

/// Checks lengths and names of a group of fields that must all have `n`
/// tuples.
fn check_fields(fields: &[NamedField], n: usize) -> Result<(), VtkError> {
    let mut seen = HashSet::new();
    for f in fields {
        if f.name.is_empty() || !seen.insert(f.name) {
            return Err(VtkError::InvalidName(f.name.to_string()));
        }
        let actual = f.data.len_against(n);
        if actual != n {
            return Err(VtkError::LengthMismatch {
                field: f.name.to_string(),
                expected: n,
                actual,
            });
        }
    }
    Ok(())
}

/// Writes one `<DataArray>` element for a field.
fn write_field(out: &mut String, indent: &str, f: &NamedField) {
    let encoded = match f.data {
        FieldData::Scalar(v) => encode_f64(v),
        FieldData::Vector2(x, y) => encode_vec3(x, y),
    };
    let _ = writeln!(
        out,
        "{indent}<DataArray type=\"Float64\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"binary\">{encoded}</DataArray>",
        xml_escape(f.name),
        f.data.components(),
    );
}

/// Writes a `<PointData>` / `<CellData>` group; the first scalar and first
/// vector field are marked as the active ones.
fn write_group(out: &mut String, tag: &str, fields: &[NamedField]) {
    let mut attrs = String::new();
    if let Some(s) = fields
        .iter()
        .find(|f| matches!(f.data, FieldData::Scalar(_)))
    {
        let _ = write!(attrs, " Scalars=\"{}\"", xml_escape(s.name));
    }
    if let Some(v) = fields
        .iter()
        .find(|f| matches!(f.data, FieldData::Vector2(..)))
    {
        let _ = write!(attrs, " Vectors=\"{}\"", xml_escape(v.name));
    }
    let _ = writeln!(out, "      <{tag}{attrs}>");
    for f in fields {
        write_field(out, "        ", f);
    }
    let _ = writeln!(out, "      </{tag}>");
}

fn header(out: &mut String, kind: &str) {
    out.push_str("<?xml version=\"1.0\"?>\n");
    let _ = writeln!(
        out,
        "<VTKFile type=\"{kind}\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"
    );
}

fn time_field_data(out: &mut String, time: f64) {
    let t = encode_f64(&[time]);
    out.push_str("    <FieldData>\n");
    for name in ["TIME", "TimeValue"] {
        let _ = writeln!(
            out,
            "      <DataArray type=\"Float64\" Name=\"{name}\" NumberOfTuples=\"1\" format=\"binary\">{t}</DataArray>"
        );
    }
    out.push_str("    </FieldData>\n");
}

/// A 2D uniform grid as VTK `ImageData` (`.vti`).
///
/// The grid has `cells = [nx, ny]` cells, i.e. `(nx+1) × (ny+1)` points in a
/// single z layer (`WholeExtent="0 nx 0 ny 0 0"`), with the given `origin`
/// (position of point (0, 0)) and `spacing` (z spacing 1).
///
/// `cell_fields` must have `nx*ny` tuples each and `point_fields`
/// `(nx+1)*(ny+1)`, both in row-major order with x fastest (index
/// `i + j*nx`, resp. `i + j*(nx+1)`). The first scalar and the first vector
/// of each group become the active `Scalars`/`Vectors`. `time` is stored as
/// field data `TIME`.
///
/// # Errors
/// [`VtkError::LengthMismatch`] for an array of the wrong length,
/// [`VtkError::InvalidSpacing`] / [`VtkError::InvalidOrigin`] for a
/// non-finite (or non-positive) spacing or non-finite origin, and
/// [`VtkError::InvalidName`] for empty or duplicate names.
pub fn image_data(
    origin: [f64; 2],
    spacing: [f64; 2],
    cells: [usize; 2],
    cell_fields: &[NamedField],
    point_fields: &[NamedField],
    time: f64,
) -> Result<Vec<u8>, VtkError> {
    if !spacing.iter().all(|s| s.is_finite() && *s > 0.0) {
        return Err(VtkError::InvalidSpacing(spacing[0], spacing[1]));
    }
    if !origin.iter().all(|o| o.is_finite()) {
        return Err(VtkError::InvalidOrigin(origin[0], origin[1]));
    }
    let [nx, ny] = cells;
    check_fields(cell_fields, nx * ny)?;
    check_fields(point_fields, (nx + 1) * (ny + 1))?;

    let mut out = String::new();
    header(&mut out, "ImageData");
    let extent = format!("0 {nx} 0 {ny} 0 0");
    let _ = writeln!(
        out,
        "  <ImageData WholeExtent=\"{extent}\" Origin=\"{} {} 0\" Spacing=\"{} {} 1\">",
        fmt_f64(origin[0]),
        fmt_f64(origin[1]),
        fmt_f64(spacing[0]),
        fmt_f64(spacing[1]),
    );
    time_field_data(&mut out, time);
    let _ = writeln!(out, "    <Piece Extent=\"{extent}\">");
    write_group(&mut out, "PointData", point_fields);
    write_group(&mut out, "CellData", cell_fields);
    out.push_str("    </Piece>\n  </ImageData>\n</VTKFile>\n");
    Ok(out.into_bytes())
}

/// Particles as VTK `PolyData` (`.vtp`): points at `(x, y, 0)`, one vertex
/// cell per point (so ParaView shows them without a glyph filter), and
/// `point_fields` of `x.len()` tuples each. `time` is stored as field data
/// `TIME`.
///
/// # Errors
/// [`VtkError::LengthMismatch`] if `y` or a field does not have `x.len()`
/// tuples, [`VtkError::InvalidName`] for empty or duplicate names.
pub fn poly_points(
    x: &[f64],
    y: &[f64],
    point_fields: &[NamedField],
    time: f64,
) -> Result<Vec<u8>, VtkError> {
    let n = x.len();
    if y.len() != n {
        return Err(VtkError::LengthMismatch {
            field: "y".to_string(),
            expected: n,
            actual: y.len(),
        });
    }
    check_fields(point_fields, n)?;

    let mut out = String::new();
    header(&mut out, "PolyData");
    out.push_str("  <PolyData>\n");
    time_field_data(&mut out, time);
    let _ = writeln!(
        out,
        "    <Piece NumberOfPoints=\"{n}\" NumberOfVerts=\"{n}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" NumberOfPolys=\"0\">"
    );
    out.push_str("      <Points>\n");
    let _ = writeln!(
        out,
        "        <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" format=\"binary\">{}</DataArray>",
        encode_vec3(x, y)
    );
    out.push_str("      </Points>\n");
    out.push_str("      <Verts>\n");
    let _ = writeln!(
        out,
        "        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"binary\">{}</DataArray>",
        encode_i64((0..n).map(|i| i as i64))
    );
    let _ = writeln!(
        out,
        "        <DataArray type=\"Int64\" Name=\"offsets\" format=\"binary\">{}</DataArray>",
        encode_i64((1..n + 1).map(|i| i as i64))
    );
    out.push_str("      </Verts>\n");
    write_group(&mut out, "PointData", point_fields);
    out.push_str("    </Piece>\n  </PolyData>\n</VTKFile>\n");
    Ok(out.into_bytes())
}

/// One entry of a [`PvdCollection`].
#[derive(Debug, Clone, PartialEq)]
struct PvdEntry {
    time: f64,
    file: String,
    part: usize,
}

/// A ParaView collection file (`.pvd`) listing datasets by time step, so
/// ParaView opens a whole run as one time series. File names are relative to
/// the `.pvd` file's directory.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PvdCollection {
    entries: Vec<PvdEntry>,
}

impl PvdCollection {
    /// An empty collection.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a dataset `file` (path relative to the `.pvd`) for simulation
    /// time `time`; `part` distinguishes several datasets of the same time
    /// (e.g. 0 for the grid, 1 for the particles).
    pub fn push(&mut self, time: f64, file: &str, part: usize) {
        self.entries.push(PvdEntry {
            time,
            file: file.to_string(),
            part,
        });
    }

    /// Number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True if no entry was pushed.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The entries as `(time, file, part)`, in push order.
    pub fn entries(&self) -> impl Iterator<Item = (f64, &str, usize)> {
        self.entries
            .iter()
            .map(|e| (e.time, e.file.as_str(), e.part))
    }

    /// The collection as XML text (entries in push order).
    pub fn to_xml(&self) -> Vec<u8> {
        let mut out = String::new();
        out.push_str("<?xml version=\"1.0\"?>\n");
        out.push_str("<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
        out.push_str("  <Collection>\n");
        for e in &self.entries {
            let _ = writeln!(
                out,
                "    <DataSet timestep=\"{}\" group=\"\" part=\"{}\" file=\"{}\"/>",
                fmt_f64(e.time),
                e.part,
                xml_escape(&e.file)
            );
        }
        out.push_str("  </Collection>\n</VTKFile>\n");
        out.into_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Minimal XML well-formedness check: tags balanced and properly nested,
    /// attributes quoted. Returns the element names in document order.
    fn check_xml(text: &str) -> Vec<String> {
        let mut stack: Vec<String> = Vec::new();
        let mut names = Vec::new();
        let mut rest = text;
        while let Some(start) = rest.find('<') {
            let after = &rest[start + 1..];
            let end = after.find('>').expect("unterminated tag");
            let tag = &after[..end];
            rest = &after[end + 1..];
            if tag.starts_with('?') {
                assert!(tag.ends_with('?'), "bad processing instruction {tag}");
                continue;
            }
            assert_eq!(tag.matches('"').count() % 2, 0, "unbalanced quotes: {tag}");
            if let Some(name) = tag.strip_prefix('/') {
                let open = stack.pop().expect("closing tag without opening");
                assert_eq!(open, name.trim(), "mismatched closing tag");
            } else {
                let self_closing = tag.ends_with('/');
                let name = tag
                    .trim_end_matches('/')
                    .split_whitespace()
                    .next()
                    .unwrap()
                    .to_string();
                names.push(name.clone());
                if !self_closing {
                    stack.push(name);
                }
            }
        }
        assert!(stack.is_empty(), "unclosed tags: {stack:?}");
        names
    }

    /// Finds the DataArray with the given Name and returns (attributes, text).
    fn data_array<'t>(text: &'t str, name: &str) -> (&'t str, &'t str) {
        let key = format!("Name=\"{name}\"");
        let pos = text.find(&key).unwrap_or_else(|| panic!("no array {name}"));
        let open = text[..pos].rfind('<').unwrap();
        let close_attr = pos + text[pos..].find('>').unwrap();
        let body_end = close_attr + text[close_attr..].find("</DataArray>").unwrap();
        (&text[open..close_attr], &text[close_attr + 1..body_end])
    }

    /// Decodes a binary inline array: checks the UInt64 byte-count header and
    /// returns the payload.
    fn decode(body: &str) -> Vec<u8> {
        let raw = STANDARD.decode(body.trim()).expect("valid base64");
        assert!(raw.len() >= 8);
        let n = u64::from_le_bytes(raw[..8].try_into().unwrap()) as usize;
        assert_eq!(n, raw.len() - 8, "header byte count");
        raw[8..].to_vec()
    }

    fn decode_f64(body: &str) -> Vec<f64> {
        decode(body)
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    fn decode_i64(body: &str) -> Vec<i64> {
        decode(body)
            .chunks_exact(8)
            .map(|c| i64::from_le_bytes(c.try_into().unwrap()))
            .collect()
    }

    #[test]
    fn image_data_structure_and_round_trip() {
        let (nx, ny) = (3, 2);
        let rho: Vec<f64> = (0..nx * ny).map(|i| i as f64 * 0.5 - 1.0).collect();
        let vx: Vec<f64> = (0..nx * ny).map(|i| i as f64).collect();
        let vy: Vec<f64> = (0..nx * ny).map(|i| -(i as f64)).collect();
        let phi: Vec<f64> = (0..(nx + 1) * (ny + 1))
            .map(|i| 1e-300 * i as f64)
            .collect();
        let bytes = image_data(
            [-1.0, 0.25],
            [0.5, 1e-7],
            [nx, ny],
            &[
                NamedField::scalar("density", &rho),
                NamedField::vector2("velocity", &vx, &vy),
            ],
            &[NamedField::scalar("phi <&>", &phi)],
            0.2,
        )
        .unwrap();
        let text = String::from_utf8(bytes).unwrap();
        let names = check_xml(&text);
        assert_eq!(
            names,
            [
                "VTKFile",
                "ImageData",
                "FieldData",
                "DataArray",
                "DataArray",
                "Piece",
                "PointData",
                "DataArray",
                "CellData",
                "DataArray",
                "DataArray"
            ]
        );
        assert!(text.contains("type=\"ImageData\""));
        assert!(text.contains("header_type=\"UInt64\""));
        assert!(text.contains("byte_order=\"LittleEndian\""));
        assert!(text.contains("WholeExtent=\"0 3 0 2 0 0\""));
        assert!(text.contains("<Piece Extent=\"0 3 0 2 0 0\">"));
        assert!(text.contains("Origin=\"-1 0.25 0\""));
        assert!(text.contains("Spacing=\"0.5 1e-7 1\""));
        assert!(text.contains("<CellData Scalars=\"density\" Vectors=\"velocity\">"));
        assert!(text.contains("Name=\"phi &lt;&amp;&gt;\""));

        let (attrs, body) = data_array(&text, "density");
        assert!(attrs.contains("type=\"Float64\""));
        assert!(attrs.contains("format=\"binary\""));
        assert!(attrs.contains("NumberOfComponents=\"1\""));
        assert_eq!(decode_f64(body), rho);

        let (attrs, body) = data_array(&text, "velocity");
        assert!(attrs.contains("NumberOfComponents=\"3\""));
        let v = decode_f64(body);
        assert_eq!(v.len(), 3 * nx * ny);
        for i in 0..nx * ny {
            assert_eq!(v[3 * i], vx[i]);
            assert_eq!(v[3 * i + 1], vy[i]);
            assert_eq!(v[3 * i + 2], 0.0);
        }

        let (_, body) = data_array(&text, "phi &lt;&amp;&gt;");
        assert_eq!(decode_f64(body), phi);
        let (attrs, body) = data_array(&text, "TIME");
        assert!(attrs.contains("NumberOfTuples=\"1\""));
        assert_eq!(decode_f64(body), vec![0.2]);
        let (_, body) = data_array(&text, "TimeValue");
        assert_eq!(decode_f64(body), vec![0.2]);
    }

    #[test]
    fn image_data_without_fields_and_empty_grid() {
        let bytes = image_data([0.0; 2], [1.0; 2], [4, 1], &[], &[], 0.0).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        check_xml(&text);
        assert!(text.contains("<CellData>"));
        let bytes = image_data([0.0; 2], [1.0; 2], [0, 0], &[], &[], 0.0).unwrap();
        check_xml(std::str::from_utf8(&bytes).unwrap());
        // A zero-length array is still a valid binary block (header only).
        let empty: [f64; 0] = [];
        let bytes = image_data(
            [0.0; 2],
            [1.0; 2],
            [0, 3],
            &[NamedField::scalar("e", &empty)],
            &[],
            1.0,
        )
        .unwrap();
        let text = String::from_utf8(bytes).unwrap();
        let (_, body) = data_array(&text, "e");
        assert!(decode_f64(body).is_empty());
    }

    #[test]
    fn image_data_length_mismatch() {
        let a = vec![0.0; 6];
        let b = vec![0.0; 5];
        let err = image_data(
            [0.0; 2],
            [1.0; 2],
            [3, 2],
            &[NamedField::scalar("rho", &b)],
            &[],
            0.0,
        )
        .unwrap_err();
        assert_eq!(
            err,
            VtkError::LengthMismatch {
                field: "rho".into(),
                expected: 6,
                actual: 5
            }
        );
        let msg = err.to_string();
        assert!(
            msg.contains("rho") && msg.contains('6') && msg.contains('5'),
            "{msg}"
        );

        // Second component of a vector too short.
        let err = image_data(
            [0.0; 2],
            [1.0; 2],
            [3, 2],
            &[NamedField::vector2("v", &a, &b)],
            &[],
            0.0,
        )
        .unwrap_err();
        assert!(
            matches!(err, VtkError::LengthMismatch { ref field, expected: 6, actual: 5 } if field == "v")
        );

        // Point data need (nx+1)*(ny+1) values.
        let err = image_data(
            [0.0; 2],
            [1.0; 2],
            [3, 2],
            &[],
            &[NamedField::scalar("p", &a)],
            0.0,
        )
        .unwrap_err();
        assert!(matches!(
            err,
            VtkError::LengthMismatch {
                expected: 12,
                actual: 6,
                ..
            }
        ));
    }

    #[test]
    fn image_data_rejects_bad_geometry_and_names() {
        for s in [
            [f64::NAN, 1.0],
            [1.0, f64::INFINITY],
            [0.0, 1.0],
            [1.0, -1.0],
        ] {
            assert!(matches!(
                image_data([0.0; 2], s, [1, 1], &[], &[], 0.0),
                Err(VtkError::InvalidSpacing(..))
            ));
        }
        assert!(matches!(
            image_data([f64::NAN, 0.0], [1.0; 2], [1, 1], &[], &[], 0.0),
            Err(VtkError::InvalidOrigin(..))
        ));
        let a = [1.0];
        assert!(matches!(
            image_data(
                [0.0; 2],
                [1.0; 2],
                [1, 1],
                &[NamedField::scalar("a", &a), NamedField::scalar("a", &a)],
                &[],
                0.0
            ),
            Err(VtkError::InvalidName(_))
        ));
        assert!(matches!(
            image_data(
                [0.0; 2],
                [1.0; 2],
                [1, 1],
                &[NamedField::scalar("", &a)],
                &[],
                0.0
            ),
            Err(VtkError::InvalidName(_))
        ));
    }

    #[test]
    fn poly_points_structure_and_round_trip() {
        let x = [0.1, 0.2, 0.3, 0.4];
        let y = [1.0, 2.0, 3.0, 4.0];
        let m = [5.0, 6.0, 7.0, f64::NAN];
        let bytes = poly_points(
            &x,
            &y,
            &[
                NamedField::scalar("mass", &m),
                NamedField::vector2("velocity", &y, &x),
            ],
            1.5,
        )
        .unwrap();
        let text = String::from_utf8(bytes).unwrap();
        check_xml(&text);
        assert!(text.contains("type=\"PolyData\""));
        assert!(text.contains("NumberOfPoints=\"4\" NumberOfVerts=\"4\""));
        let p = decode_f64(data_array(&text, "Points").1);
        assert_eq!(
            p,
            vec![0.1, 1.0, 0.0, 0.2, 2.0, 0.0, 0.3, 3.0, 0.0, 0.4, 4.0, 0.0]
        );
        let (attrs, body) = data_array(&text, "connectivity");
        assert!(attrs.contains("type=\"Int64\""));
        assert_eq!(decode_i64(body), vec![0, 1, 2, 3]);
        assert_eq!(decode_i64(data_array(&text, "offsets").1), vec![1, 2, 3, 4]);
        let mass = decode_f64(data_array(&text, "mass").1);
        assert_eq!(&mass[..3], &m[..3]);
        assert!(mass[3].is_nan());
        let v = decode_f64(data_array(&text, "velocity").1);
        assert_eq!(&v[..3], &[1.0, 0.1, 0.0]);
        assert_eq!(decode_f64(data_array(&text, "TIME").1), vec![1.5]);
    }

    #[test]
    fn poly_points_empty_and_mismatch() {
        let bytes = poly_points(&[], &[], &[], 0.0).unwrap();
        let text = String::from_utf8(bytes).unwrap();
        check_xml(&text);
        assert!(decode_f64(data_array(&text, "Points").1).is_empty());

        let err = poly_points(&[1.0, 2.0], &[1.0], &[], 0.0).unwrap_err();
        assert_eq!(
            err,
            VtkError::LengthMismatch {
                field: "y".into(),
                expected: 2,
                actual: 1
            }
        );
        let err = poly_points(
            &[1.0, 2.0],
            &[1.0, 2.0],
            &[NamedField::scalar("m", &[1.0])],
            0.0,
        )
        .unwrap_err();
        assert!(
            matches!(err, VtkError::LengthMismatch { ref field, expected: 2, actual: 1 } if field == "m")
        );
    }

    #[test]
    fn pvd_collection() {
        let mut c = PvdCollection::new();
        assert!(c.is_empty());
        let empty = String::from_utf8(c.to_xml()).unwrap();
        check_xml(&empty);
        c.push(0.0, "grid_0000.vti", 0);
        c.push(0.0, "particles_0000.vtp", 1);
        c.push(1e-5, "a&b.vti", 0);
        assert_eq!(c.len(), 3);
        let text = String::from_utf8(c.to_xml()).unwrap();
        let names = check_xml(&text);
        assert_eq!(
            names,
            ["VTKFile", "Collection", "DataSet", "DataSet", "DataSet"]
        );
        assert!(text.contains("type=\"Collection\""));
        assert!(text.contains(
            "<DataSet timestep=\"0\" group=\"\" part=\"1\" file=\"particles_0000.vtp\"/>"
        ));
        assert!(text.contains("timestep=\"1e-5\" group=\"\" part=\"0\" file=\"a&amp;b.vti\""));
    }

    #[test]
    fn number_formatting_round_trips() {
        for v in [
            0.0, -0.0, 1.0, 0.1, 1e-7, 1e300, -2.5e-310, 123456.789, 1e15,
        ] {
            let s = fmt_f64(v);
            assert_eq!(s.parse::<f64>().unwrap(), v, "{s}");
        }
        assert_eq!(fmt_f64(1e-7), "1e-7");
        assert_eq!(fmt_f64(0.25), "0.25");
    }
}
