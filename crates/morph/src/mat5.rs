//! MAT-file level 5 reader and writer (our own code; the format is MathWorks'
//! published "MAT-File Format" document).
//!
//! A file is a 128-byte header (116 bytes of text, an 8-byte subsystem offset, a
//! 2-byte version 0x0100 and the endian indicator `IM`/`MI`) followed by tagged
//! data elements. A tag is 8 bytes (`u32` type, `u32` byte count) and the data is
//! padded to 8 bytes; the *small element* form packs a type and count ≤ 4 into
//! the first 4 bytes and the data into the next 4. Top-level elements are
//! `miMATRIX` (14) or `miCOMPRESSED` (15, a zlib stream holding one element).
//! A matrix holds array flags (class, complex/global/logical bits), dimensions,
//! a name and then, by class: a real part and an optional imaginary part
//! (numeric classes, stored in any numeric type and converted to the class),
//! characters, struct fields (field-name length, names, one matrix per element
//! and field) or cell elements. Data are column-major (MATLAB order).
//!
//! Supported: numeric N-D arrays of every class (double, single, int8–64,
//! uint8–64, logical), char, struct and cell arrays, both byte orders, and
//! compressed elements. Not supported (typed error): sparse and object arrays,
//! v7.3 (HDF5) files and v4 files. Sizes are bounded by [`Limits`].

// The conversion macros cast between every pair of numeric types, a type to itself included.
#![allow(clippy::unnecessary_cast)]

use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::Mat5Error;

type Result<T> = std::result::Result<T, Mat5Error>;

// Data types (miXXX).
const MI_INT8: u32 = 1;
const MI_UINT8: u32 = 2;
const MI_INT16: u32 = 3;
const MI_UINT16: u32 = 4;
const MI_INT32: u32 = 5;
const MI_UINT32: u32 = 6;
const MI_SINGLE: u32 = 7;
const MI_DOUBLE: u32 = 9;
const MI_INT64: u32 = 12;
const MI_UINT64: u32 = 13;
const MI_MATRIX: u32 = 14;
const MI_COMPRESSED: u32 = 15;
const MI_UTF8: u32 = 16;
const MI_UTF16: u32 = 17;
const MI_UTF32: u32 = 18;

// Array classes (mxXXX_CLASS).
const MX_CELL: u8 = 1;
const MX_STRUCT: u8 = 2;
const MX_OBJECT: u8 = 3;
const MX_CHAR: u8 = 4;
const MX_SPARSE: u8 = 5;

/// Numeric array classes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NumClass {
    Double,
    Single,
    Int8,
    Uint8,
    Int16,
    Uint16,
    Int32,
    Uint32,
    Int64,
    Uint64,
}

impl NumClass {
    fn from_mx(c: u8) -> Option<Self> {
        Some(match c {
            6 => NumClass::Double,
            7 => NumClass::Single,
            8 => NumClass::Int8,
            9 => NumClass::Uint8,
            10 => NumClass::Int16,
            11 => NumClass::Uint16,
            12 => NumClass::Int32,
            13 => NumClass::Uint32,
            14 => NumClass::Int64,
            15 => NumClass::Uint64,
            _ => return None,
        })
    }
    fn mx(self) -> u8 {
        match self {
            NumClass::Double => 6,
            NumClass::Single => 7,
            NumClass::Int8 => 8,
            NumClass::Uint8 => 9,
            NumClass::Int16 => 10,
            NumClass::Uint16 => 11,
            NumClass::Int32 => 12,
            NumClass::Uint32 => 13,
            NumClass::Int64 => 14,
            NumClass::Uint64 => 15,
        }
    }
}

/// Numeric data, in the array's class type, column-major.
#[derive(Clone, Debug, PartialEq)]
pub enum NumData {
    F64(Vec<f64>),
    F32(Vec<f32>),
    I8(Vec<i8>),
    U8(Vec<u8>),
    I16(Vec<i16>),
    U16(Vec<u16>),
    I32(Vec<i32>),
    U32(Vec<u32>),
    I64(Vec<i64>),
    U64(Vec<u64>),
}

macro_rules! each_num {
    ($d:expr, $v:ident => $e:expr) => {
        match $d {
            NumData::F64($v) => $e,
            NumData::F32($v) => $e,
            NumData::I8($v) => $e,
            NumData::U8($v) => $e,
            NumData::I16($v) => $e,
            NumData::U16($v) => $e,
            NumData::I32($v) => $e,
            NumData::U32($v) => $e,
            NumData::I64($v) => $e,
            NumData::U64($v) => $e,
        }
    };
}

impl NumData {
    /// Number of elements.
    pub fn len(&self) -> usize {
        each_num!(self, v => v.len())
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The values converted to f64 (64-bit integers beyond 2⁵³ lose precision).
    pub fn to_f64(&self) -> Vec<f64> {
        each_num!(self, v => v.iter().map(|&x| x as f64).collect())
    }
    /// The values converted to f32.
    pub fn to_f32(&self) -> Vec<f32> {
        each_num!(self, v => v.iter().map(|&x| x as f32).collect())
    }
    fn class(&self) -> NumClass {
        match self {
            NumData::F64(_) => NumClass::Double,
            NumData::F32(_) => NumClass::Single,
            NumData::I8(_) => NumClass::Int8,
            NumData::U8(_) => NumClass::Uint8,
            NumData::I16(_) => NumClass::Int16,
            NumData::U16(_) => NumClass::Uint16,
            NumData::I32(_) => NumClass::Int32,
            NumData::U32(_) => NumClass::Uint32,
            NumData::I64(_) => NumClass::Int64,
            NumData::U64(_) => NumClass::Uint64,
        }
    }
}

/// The contents of an array.
#[derive(Clone, Debug, PartialEq)]
pub enum MatValue {
    /// A numeric (or logical) array.
    Numeric { real: NumData, imag: Option<NumData> },
    /// A character array (the characters in column-major order).
    Char(String),
    /// A struct array: `values[element · fields.len() + field]`.
    Struct { fields: Vec<String>, values: Vec<MatArray> },
    /// A cell array, column-major.
    Cell(Vec<MatArray>),
}

/// One named MATLAB array.
#[derive(Clone, Debug, PartialEq)]
pub struct MatArray {
    pub name: String,
    /// Dimensions (at least 2).
    pub dims: Vec<usize>,
    pub value: MatValue,
    /// The logical flag (a uint8 array of booleans).
    pub logical: bool,
}

impl MatArray {
    /// A real numeric array. `data.len()` must equal the product of `dims`.
    pub fn numeric(name: impl Into<String>, dims: Vec<usize>, data: NumData) -> Self {
        MatArray { name: name.into(), dims, value: MatValue::Numeric { real: data, imag: None }, logical: false }
    }

    /// A real double matrix `rows × cols` from column-major data.
    pub fn f64_matrix(name: impl Into<String>, rows: usize, cols: usize, col_major: Vec<f64>) -> Self {
        MatArray::numeric(name, vec![rows, cols], NumData::F64(col_major))
    }

    /// Number of elements (product of the dimensions).
    pub fn numel(&self) -> usize {
        self.dims.iter().product()
    }

    /// First dimension (rows).
    pub fn rows(&self) -> usize {
        self.dims.first().copied().unwrap_or(0)
    }

    /// Product of the dimensions after the first (columns of a matrix).
    pub fn cols(&self) -> usize {
        self.dims.iter().skip(1).product()
    }

    /// The real numeric data, if this is a numeric array.
    pub fn real(&self) -> Option<&NumData> {
        match &self.value {
            MatValue::Numeric { real, .. } => Some(real),
            _ => None,
        }
    }

    /// Whether it is numeric and complex.
    pub fn is_complex(&self) -> bool {
        matches!(&self.value, MatValue::Numeric { imag: Some(_), .. })
    }

    /// The struct field `name` of element `index`.
    pub fn field(&self, name: &str, index: usize) -> Option<&MatArray> {
        match &self.value {
            MatValue::Struct { fields, values } => {
                let f = fields.iter().position(|x| x == name)?;
                values.get(index * fields.len() + f)
            }
            _ => None,
        }
    }
}

/// Reader limits (DESIGN §10: absurd sizes are rejected before allocation).
#[derive(Clone, Copy, Debug)]
pub struct Limits {
    /// Largest decoded array, in bytes of its class type.
    pub max_array_bytes: u64,
    /// Largest total of decompressed bytes over the file.
    pub max_inflated_bytes: u64,
    /// Deepest nesting of structs and cells.
    pub max_depth: usize,
    /// Most dimensions of an array.
    pub max_dims: usize,
}

impl Default for Limits {
    fn default() -> Self {
        Limits { max_array_bytes: 4 << 30, max_inflated_bytes: 8 << 30, max_depth: 16, max_dims: 32 }
    }
}

/// A parsed MAT file: its top-level arrays in file order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MatFile {
    /// The 116-byte descriptive text of the header (trimmed).
    pub description: String,
    pub arrays: Vec<MatArray>,
}

impl MatFile {
    /// Reads and parses a file with the default limits.
    pub fn read(path: &Path) -> Result<MatFile> {
        let bytes = std::fs::read(path).map_err(|e| Mat5Error::Io { path: path.into(), source: e })?;
        MatFile::parse(&bytes, path, Limits::default())
    }

    /// Parses bytes; `path` only labels errors.
    pub fn parse(bytes: &[u8], path: &Path, limits: Limits) -> Result<MatFile> {
        let mut p = Parser { path: path.to_path_buf(), limits, big_endian: false, inflated: 0 };
        p.file(bytes)
    }

    /// The top-level array called `name`.
    pub fn get(&self, name: &str) -> Option<&MatArray> {
        self.arrays.iter().find(|a| a.name == name)
    }
}

struct Parser {
    path: PathBuf,
    limits: Limits,
    big_endian: bool,
    inflated: u64,
}

/// A byte window with an absolute offset for error messages.
#[derive(Clone, Copy)]
struct Win<'a> {
    b: &'a [u8],
    at: u64,
}

impl Parser {
    fn decode(&self, offset: u64, reason: impl Into<String>) -> Mat5Error {
        Mat5Error::Decode { path: self.path.clone(), offset, reason: reason.into() }
    }

    fn u32_at(&self, b: &[u8]) -> u32 {
        let a = [b[0], b[1], b[2], b[3]];
        if self.big_endian {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        }
    }

    fn file(&mut self, bytes: &[u8]) -> Result<MatFile> {
        if bytes.len() < 128 {
            return Err(Mat5Error::Truncated {
                path: self.path.clone(),
                offset: 0,
                needed: 128,
                available: bytes.len() as u64,
            });
        }
        let text = String::from_utf8_lossy(&bytes[..116]).trim_end_matches(['\0', ' ']).to_string();
        if bytes.len() >= 520 && &bytes[512..520] == b"\x89HDF\r\n\x1a\n" || text.contains("MATLAB 7.3") {
            return Err(Mat5Error::Unsupported {
                path: self.path.clone(),
                what: "MAT v7.3 (HDF5) file; save with -v7 or -v6".into(),
            });
        }
        match &bytes[126..128] {
            b"IM" => self.big_endian = false,
            b"MI" => self.big_endian = true,
            _ => {
                return Err(
                    self.decode(126, "no MAT v5 endian indicator (not a MAT v5 file; v4 files are not supported)")
                )
            }
        }
        let version = if self.big_endian {
            u16::from_be_bytes([bytes[124], bytes[125]])
        } else {
            u16::from_le_bytes([bytes[124], bytes[125]])
        };
        if version != 0x0100 {
            return Err(self.decode(124, format!("MAT version 0x{version:04x}, expected 0x0100")));
        }
        let mut out = MatFile { description: text, arrays: Vec::new() };
        let mut w = Win { b: &bytes[128..], at: 128 };
        while !w.b.is_empty() {
            let (ty, data, rest) = self.element(w, true)?;
            match ty {
                MI_MATRIX => out.arrays.push(self.matrix(data, 0)?),
                MI_COMPRESSED => {
                    let inflated = self.inflate(data)?;
                    let mut iw = Win { b: &inflated, at: 0 };
                    // One element per compressed block (MATLAB); accept several.
                    while !iw.b.is_empty() {
                        let (ity, idata, irest) = self.element(iw, false)?;
                        if ity == MI_MATRIX {
                            out.arrays.push(self.matrix(idata, 0)?);
                        }
                        iw = irest;
                    }
                }
                _ => {} // other top-level elements carry nothing we read
            }
            w = rest;
        }
        Ok(out)
    }

    /// Splits one tagged element off `w`: (type, data, rest). Top-level compressed
    /// elements are not padded; all others are padded to 8 bytes (a missing final
    /// padding at the end of the buffer is tolerated).
    fn element<'a>(&self, w: Win<'a>, top: bool) -> Result<(u32, Win<'a>, Win<'a>)> {
        if w.b.len() < 8 {
            return Err(Mat5Error::Truncated {
                path: self.path.clone(),
                offset: w.at,
                needed: 8,
                available: w.b.len() as u64,
            });
        }
        let first = self.u32_at(&w.b[0..4]);
        if first >> 16 != 0 {
            // Small data element: type in the low 16 bits, count in the high 16.
            let (ty, n) = (first & 0xffff, (first >> 16) as usize);
            if n > 4 {
                return Err(self.decode(w.at, format!("small data element with {n} bytes")));
            }
            let data = Win { b: &w.b[4..4 + n], at: w.at + 4 };
            return Ok((ty, data, Win { b: &w.b[8..], at: w.at + 8 }));
        }
        let ty = first;
        let n = self.u32_at(&w.b[4..8]) as u64;
        let avail = (w.b.len() - 8) as u64;
        if n > avail {
            return Err(Mat5Error::Truncated {
                path: self.path.clone(),
                offset: w.at,
                needed: n + 8,
                available: avail + 8,
            });
        }
        let n = n as usize;
        let data = Win { b: &w.b[8..8 + n], at: w.at + 8 };
        let padded = if top && ty == MI_COMPRESSED { n } else { (n + 7) & !7 };
        let next = (8 + padded).min(w.b.len());
        Ok((ty, data, Win { b: &w.b[next..], at: w.at + next as u64 }))
    }

    fn inflate(&mut self, data: Win<'_>) -> Result<Vec<u8>> {
        let left = self.limits.max_inflated_bytes.saturating_sub(self.inflated);
        let mut out = Vec::new();
        let mut dec = flate2::read::ZlibDecoder::new(data.b).take(left.saturating_add(1));
        dec.read_to_end(&mut out).map_err(|e| self.decode(data.at, format!("bad compressed element: {e}")))?;
        if out.len() as u64 > left {
            return Err(Mat5Error::Limit {
                path: self.path.clone(),
                what: "decompressed size",
                value: self.inflated + out.len() as u64,
                limit: self.limits.max_inflated_bytes,
            });
        }
        self.inflated += out.len() as u64;
        Ok(out)
    }

    fn matrix(&mut self, data: Win<'_>, depth: usize) -> Result<MatArray> {
        if depth > self.limits.max_depth {
            return Err(Mat5Error::Limit {
                path: self.path.clone(),
                what: "struct/cell nesting depth",
                value: depth as u64,
                limit: self.limits.max_depth as u64,
            });
        }
        if data.b.is_empty() {
            // An empty matrix (used for empty cells and struct fields).
            return Ok(MatArray::numeric("", vec![0, 0], NumData::F64(Vec::new())));
        }
        let (fty, flags, rest) = self.element(data, false)?;
        if fty != MI_UINT32 || flags.b.len() != 8 {
            return Err(self.decode(flags.at, "array flags are not 2 × miUINT32"));
        }
        let fw = self.u32_at(&flags.b[0..4]);
        let class = (fw & 0xff) as u8;
        let bits = (fw >> 8) & 0xff;
        let (complex, logical) = (bits & 0x08 != 0, bits & 0x02 != 0);
        let (dty, dimw, rest) = self.element(rest, false)?;
        if dty != MI_INT32 || dimw.b.len() % 4 != 0 || dimw.b.len() < 8 {
            return Err(self.decode(dimw.at, "dimensions are not ≥ 2 × miINT32"));
        }
        let nd = dimw.b.len() / 4;
        if nd > self.limits.max_dims {
            return Err(Mat5Error::Limit {
                path: self.path.clone(),
                what: "number of dimensions",
                value: nd as u64,
                limit: self.limits.max_dims as u64,
            });
        }
        let mut dims = Vec::with_capacity(nd);
        for c in dimw.b.chunks_exact(4) {
            let d = self.u32_at(c) as i32;
            if d < 0 {
                return Err(self.decode(dimw.at, format!("negative dimension {d}")));
            }
            dims.push(d as usize);
        }
        let numel = dims.iter().try_fold(1u64, |a, &d| a.checked_mul(d as u64)).unwrap_or(u64::MAX);
        let (nty, namew, mut rest) = self.element(rest, false)?;
        if nty != MI_INT8 && nty != MI_UINT8 && nty != MI_UTF8 {
            return Err(self.decode(namew.at, "array name is not miINT8"));
        }
        let name = String::from_utf8_lossy(namew.b).into_owned();
        let value = match class {
            MX_CELL | MX_STRUCT => {
                // Each element needs at least an 8-byte tag: bound the count by the bytes left.
                if numel > rest.b.len() as u64 / 8 + 1 {
                    return Err(self.decode(data.at, format!("{numel} elements cannot fit in {} bytes", rest.b.len())));
                }
                let mut fields = Vec::new();
                if class == MX_STRUCT {
                    let (lt, lw, r) = self.element(rest, false)?;
                    if lt != MI_INT32 || lw.b.len() != 4 {
                        return Err(self.decode(lw.at, "struct field-name length is not one miINT32"));
                    }
                    let len = self.u32_at(lw.b) as usize;
                    let (nt, nw, r) = self.element(r, false)?;
                    if nt != MI_INT8 || len == 0 || nw.b.len() % len != 0 {
                        return Err(self.decode(nw.at, "bad struct field names"));
                    }
                    for c in nw.b.chunks_exact(len) {
                        let end = c.iter().position(|&b| b == 0).unwrap_or(c.len());
                        fields.push(String::from_utf8_lossy(&c[..end]).into_owned());
                    }
                    rest = r;
                }
                let count = if class == MX_STRUCT { numel.saturating_mul(fields.len() as u64) } else { numel };
                if count > rest.b.len() as u64 / 8 + 1 {
                    return Err(
                        self.decode(data.at, format!("{count} sub-arrays cannot fit in {} bytes", rest.b.len()))
                    );
                }
                let mut values = Vec::with_capacity(count as usize);
                for _ in 0..count {
                    let (st, sw, r) = self.element(rest, false)?;
                    if st != MI_MATRIX {
                        return Err(self.decode(sw.at, format!("struct/cell element of type {st}, expected miMATRIX")));
                    }
                    values.push(self.matrix(sw, depth + 1)?);
                    rest = r;
                }
                if class == MX_STRUCT {
                    MatValue::Struct { fields, values }
                } else {
                    MatValue::Cell(values)
                }
            }
            MX_CHAR => {
                let (ct, cw, _) = self.element(rest, false)?;
                MatValue::Char(self.chars(ct, cw)?)
            }
            MX_SPARSE => {
                return Err(Mat5Error::Unsupported { path: self.path.clone(), what: format!("sparse array '{name}'") })
            }
            MX_OBJECT => {
                return Err(Mat5Error::Unsupported { path: self.path.clone(), what: format!("object array '{name}'") })
            }
            c => {
                let Some(nc) = NumClass::from_mx(c) else {
                    return Err(self.decode(flags.at, format!("unknown array class {c}")));
                };
                let esize = match nc {
                    NumClass::Double | NumClass::Int64 | NumClass::Uint64 => 8,
                    NumClass::Single | NumClass::Int32 | NumClass::Uint32 => 4,
                    NumClass::Int16 | NumClass::Uint16 => 2,
                    _ => 1,
                };
                if numel.saturating_mul(esize) > self.limits.max_array_bytes {
                    return Err(Mat5Error::Limit {
                        path: self.path.clone(),
                        what: "array size in bytes",
                        value: numel.saturating_mul(esize),
                        limit: self.limits.max_array_bytes,
                    });
                }
                let (rt, rw, r) = self.element(rest, false)?;
                let real = self.numbers(rt, rw, nc, numel)?;
                let imag = if complex {
                    let (it, iw, _) = self.element(r, false)?;
                    Some(self.numbers(it, iw, nc, numel)?)
                } else {
                    None
                };
                MatValue::Numeric { real, imag }
            }
        };
        Ok(MatArray { name, dims, value, logical })
    }

    fn chars(&self, ty: u32, w: Win<'_>) -> Result<String> {
        Ok(match ty {
            MI_UTF8 | MI_UINT8 | MI_INT8 => String::from_utf8_lossy(w.b).into_owned(),
            MI_UINT16 | MI_UTF16 => {
                let units: Vec<u16> =
                    w.b.chunks_exact(2)
                        .map(|c| {
                            if self.big_endian {
                                u16::from_be_bytes([c[0], c[1]])
                            } else {
                                u16::from_le_bytes([c[0], c[1]])
                            }
                        })
                        .collect();
                String::from_utf16_lossy(&units)
            }
            MI_UTF32 | MI_UINT32 | MI_INT32 => {
                w.b.chunks_exact(4).map(|c| char::from_u32(self.u32_at(c)).unwrap_or('\u{fffd}')).collect()
            }
            t => return Err(self.decode(w.at, format!("character data of type {t}"))),
        })
    }

    /// Decodes a numeric data element of any stored type into the class type.
    fn numbers(&self, ty: u32, w: Win<'_>, class: NumClass, numel: u64) -> Result<NumData> {
        let size = match ty {
            MI_INT8 | MI_UINT8 => 1,
            MI_INT16 | MI_UINT16 => 2,
            MI_INT32 | MI_UINT32 | MI_SINGLE => 4,
            MI_DOUBLE | MI_INT64 | MI_UINT64 => 8,
            t => return Err(self.decode(w.at, format!("numeric data of type {t}"))),
        };
        if w.b.len() as u64 != numel.saturating_mul(size) {
            return Err(self.decode(w.at, format!("{} data bytes for {numel} elements of {size} bytes", w.b.len())));
        }
        let be = self.big_endian;
        macro_rules! rd {
            ($t:ty, $n:expr) => {
                w.b.chunks_exact($n).map(|c| {
                    let mut a = [0u8; $n];
                    a.copy_from_slice(c);
                    if be {
                        <$t>::from_be_bytes(a)
                    } else {
                        <$t>::from_le_bytes(a)
                    }
                })
            };
        }
        macro_rules! conv {
            ($it:expr) => {
                match class {
                    NumClass::Double => NumData::F64($it.map(|x| x as f64).collect()),
                    NumClass::Single => NumData::F32($it.map(|x| x as f32).collect()),
                    NumClass::Int8 => NumData::I8($it.map(|x| x as i8).collect()),
                    NumClass::Uint8 => NumData::U8($it.map(|x| x as u8).collect()),
                    NumClass::Int16 => NumData::I16($it.map(|x| x as i16).collect()),
                    NumClass::Uint16 => NumData::U16($it.map(|x| x as u16).collect()),
                    NumClass::Int32 => NumData::I32($it.map(|x| x as i32).collect()),
                    NumClass::Uint32 => NumData::U32($it.map(|x| x as u32).collect()),
                    NumClass::Int64 => NumData::I64($it.map(|x| x as i64).collect()),
                    NumClass::Uint64 => NumData::U64($it.map(|x| x as u64).collect()),
                }
            };
        }
        Ok(match ty {
            MI_INT8 => conv!(w.b.iter().map(|&x| x as i8)),
            MI_UINT8 => conv!(w.b.iter().copied()),
            MI_INT16 => conv!(rd!(i16, 2)),
            MI_UINT16 => conv!(rd!(u16, 2)),
            MI_INT32 => conv!(rd!(i32, 4)),
            MI_UINT32 => conv!(rd!(u32, 4)),
            MI_SINGLE => conv!(rd!(f32, 4)),
            MI_DOUBLE => conv!(rd!(f64, 8)),
            MI_INT64 => conv!(rd!(i64, 8)),
            _ => conv!(rd!(u64, 8)),
        })
    }
}

// ---------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------

/// Writes arrays as a little-endian MAT v5 file (each array zlib-compressed when
/// `compress`), atomically (temporary file + rename). Output is deterministic.
pub fn write(path: &Path, arrays: &[MatArray], compress: bool) -> Result<()> {
    let bytes = to_bytes(arrays, compress)?;
    let io = |e| Mat5Error::Io { path: path.into(), source: e };
    let tmp = path.with_extension(format!("tmp-{}", std::process::id()));
    std::fs::write(&tmp, &bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

/// The bytes of a MAT v5 file holding `arrays`.
pub fn to_bytes(arrays: &[MatArray], compress: bool) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut text = b"MATLAB 5.0 MAT-file, Platform: hifihead, Created by: hifihead-morph mat5 writer".to_vec();
    text.resize(116, b' ');
    out.extend_from_slice(&text);
    out.extend_from_slice(&[0u8; 8]);
    out.extend_from_slice(&0x0100u16.to_le_bytes());
    out.extend_from_slice(b"IM");
    for a in arrays {
        let mut m = Vec::new();
        matrix_bytes(a, &mut m)?;
        if compress {
            use std::io::Write;
            let mut enc = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
            enc.write_all(&m).map_err(|e| Mat5Error::Io { path: "<memory>".into(), source: e })?;
            let z = enc.finish().map_err(|e| Mat5Error::Io { path: "<memory>".into(), source: e })?;
            out.extend_from_slice(&MI_COMPRESSED.to_le_bytes());
            out.extend_from_slice(&(z.len() as u32).to_le_bytes());
            out.extend_from_slice(&z);
        } else {
            out.extend_from_slice(&m);
        }
    }
    Ok(out)
}

fn put_element(out: &mut Vec<u8>, ty: u32, data: &[u8]) {
    if data.len() <= 4 && ty != MI_MATRIX {
        out.extend_from_slice(&(((data.len() as u32) << 16) | ty).to_le_bytes());
        let mut d = [0u8; 4];
        d[..data.len()].copy_from_slice(data);
        out.extend_from_slice(&d);
    } else {
        out.extend_from_slice(&ty.to_le_bytes());
        out.extend_from_slice(&(data.len() as u32).to_le_bytes());
        out.extend_from_slice(data);
        out.resize(out.len() + ((8 - data.len() % 8) % 8), 0);
    }
}

fn num_bytes(d: &NumData) -> (u32, Vec<u8>) {
    match d {
        NumData::F64(v) => (MI_DOUBLE, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        NumData::F32(v) => (MI_SINGLE, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        NumData::I8(v) => (MI_INT8, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        NumData::U8(v) => (MI_UINT8, v.clone()),
        NumData::I16(v) => (MI_INT16, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        NumData::U16(v) => (MI_UINT16, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        NumData::I32(v) => (MI_INT32, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        NumData::U32(v) => (MI_UINT32, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        NumData::I64(v) => (MI_INT64, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
        NumData::U64(v) => (MI_UINT64, v.iter().flat_map(|x| x.to_le_bytes()).collect()),
    }
}

fn matrix_bytes(a: &MatArray, out: &mut Vec<u8>) -> Result<()> {
    let bad = |what: String| Mat5Error::Decode { path: "<writer>".into(), offset: 0, reason: what };
    if a.dims.len() < 2 || a.dims.iter().any(|&d| d > i32::MAX as usize) {
        return Err(bad(format!("array '{}': dimensions {:?}", a.name, a.dims)));
    }
    let mut body = Vec::new();
    let (class, complex) = match &a.value {
        MatValue::Numeric { real, imag } => {
            if real.len() != a.numel()
                || imag.as_ref().is_some_and(|i| i.len() != a.numel() || i.class() != real.class())
            {
                return Err(bad(format!("array '{}': data length does not match dimensions", a.name)));
            }
            (real.class().mx(), imag.is_some())
        }
        MatValue::Char(_) => (MX_CHAR, false),
        MatValue::Struct { .. } => (MX_STRUCT, false),
        MatValue::Cell(_) => (MX_CELL, false),
    };
    let flags = (class as u32) | if complex { 0x0800 } else { 0 } | if a.logical { 0x0200 } else { 0 };
    let mut f = flags.to_le_bytes().to_vec();
    f.extend_from_slice(&0u32.to_le_bytes());
    put_element(&mut body, MI_UINT32, &f);
    let dims: Vec<u8> = a.dims.iter().flat_map(|&d| (d as i32).to_le_bytes()).collect();
    put_element(&mut body, MI_INT32, &dims);
    put_element(&mut body, MI_INT8, a.name.as_bytes());
    match &a.value {
        MatValue::Numeric { real, imag } => {
            let (t, b) = num_bytes(real);
            put_element(&mut body, t, &b);
            if let Some(i) = imag {
                let (t, b) = num_bytes(i);
                put_element(&mut body, t, &b);
            }
        }
        MatValue::Char(s) => {
            let units: Vec<u16> = s.encode_utf16().collect();
            if units.len() != a.numel() {
                return Err(bad(format!("char array '{}': {} characters for {:?}", a.name, units.len(), a.dims)));
            }
            let b: Vec<u8> = units.iter().flat_map(|u| u.to_le_bytes()).collect();
            put_element(&mut body, MI_UINT16, &b);
        }
        MatValue::Struct { fields, values } => {
            let len = fields.iter().map(|f| f.len() + 1).max().unwrap_or(1).max(1);
            if values.len() != a.numel() * fields.len() {
                return Err(bad(format!("struct '{}': {} values for {} fields", a.name, values.len(), fields.len())));
            }
            put_element(&mut body, MI_INT32, &(len as i32).to_le_bytes());
            let mut names = Vec::new();
            for f in fields {
                let mut n = f.as_bytes().to_vec();
                n.resize(len, 0);
                names.extend_from_slice(&n);
            }
            put_element(&mut body, MI_INT8, &names);
            for v in values {
                let mut v = v.clone();
                v.name.clear();
                matrix_bytes(&v, &mut body)?;
            }
        }
        MatValue::Cell(values) => {
            if values.len() != a.numel() {
                return Err(bad(format!("cell '{}': {} values for {:?}", a.name, values.len(), a.dims)));
            }
            for v in values {
                let mut v = v.clone();
                v.name.clear();
                matrix_bytes(&v, &mut body)?;
            }
        }
    }
    put_element(out, MI_MATRIX, &body);
    Ok(())
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn small_elements_and_padding() {
        let mut out = Vec::new();
        put_element(&mut out, MI_INT8, b"ab");
        assert_eq!(out, [1, 0, 2, 0, b'a', b'b', 0, 0]);
        let mut out = Vec::new();
        put_element(&mut out, MI_INT8, b"abcde");
        assert_eq!(out.len(), 16);
    }
}
