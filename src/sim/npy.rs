//! A reader for the one NumPy `.npy` layout BARN's reference paths use: a 2-column,
//! little-endian `int64`, C-order array (`descr '<i8'`, `shape (n, 2)`).
//!
//! Format (numpy's `format.py`): the magic `\x93NUMPY`, a major and a minor version byte, the
//! header length (u16 little-endian for version 1, u32 for versions 2 and 3), the header (a
//! Python dict literal, ASCII; UTF-8 in version 3) padded with spaces and a newline, then the
//! raw data. Everything else (another dtype, Fortran order, another shape, a truncated or
//! over-long file) is refused with a message naming the file: a wrong reference path would
//! silently skew every BARN metric, so guessing is worse than stopping.

use std::path::Path;

use crate::error::{Error, Result};

/// Largest `.npy` file accepted, bytes (1 MiB, about 65,000 cells; BARN's are under 1 KB).
pub const MAX_NPY_BYTES: u64 = 1 << 20;
/// Largest header accepted, bytes. numpy pads headers to 64 bytes and writes about 128 for a
/// 2-D array; a longer one is not a reference path.
pub const MAX_HEADER_BYTES: usize = 4096;
/// The magic string every `.npy` file starts with.
const MAGIC: &[u8] = b"\x93NUMPY";
/// Bytes of one `int64`.
const I64_BYTES: usize = 8;
/// Columns of a cell array: (i, j).
const COLUMNS: usize = 2;

/// Reads a `.npy` file of `(i, j)` integer cells (at most [`MAX_NPY_BYTES`]).
pub fn read_cells(path: &Path) -> Result<Vec<[i64; 2]>> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, "cannot read", e))?;
    let mut bytes = Vec::new();
    file.take(MAX_NPY_BYTES + 1).read_to_end(&mut bytes).map_err(|e| Error::io(path, "cannot read", e))?;
    if bytes.len() as u64 > MAX_NPY_BYTES {
        return Err(Error::parse(
            path,
            format!("the file is larger than {MAX_NPY_BYTES} bytes, the limit for a .npy path file"),
        ));
    }
    parse_cells(&bytes, path)
}

/// Parses the bytes of a `.npy` file of `(i, j)` cells; `path` is only for messages.
pub fn parse_cells(bytes: &[u8], path: &Path) -> Result<Vec<[i64; 2]>> {
    let bad = |msg: String| {
        Error::parse(
            path,
            format!("{msg} (expected a NumPy .npy file holding an (n, 2) int64 array, as numpy.save writes it)"),
        )
    };
    if bytes.len() < MAGIC.len() + 2 || &bytes[..MAGIC.len()] != MAGIC {
        return Err(bad("not a .npy file: it does not start with the magic \\x93NUMPY".into()));
    }
    let major = bytes[MAGIC.len()];
    let at = MAGIC.len() + 2;
    let (header_len, header_start) = match major {
        1 => {
            let b = bytes.get(at..at + 2).ok_or_else(|| bad("truncated before the header length".into()))?;
            (usize::from(u16::from_le_bytes([b[0], b[1]])), at + 2)
        }
        2 | 3 => {
            let b = bytes.get(at..at + 4).ok_or_else(|| bad("truncated before the header length".into()))?;
            let len = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
            (usize::try_from(len).unwrap_or(usize::MAX), at + 4)
        }
        v => return Err(bad(format!("format version {v} is not supported (versions 1, 2 and 3 are)"))),
    };
    if header_len > MAX_HEADER_BYTES {
        return Err(bad(format!("the header is {header_len} bytes, more than the {MAX_HEADER_BYTES} accepted")));
    }
    let header = bytes
        .get(header_start..header_start + header_len)
        .ok_or_else(|| bad(format!("truncated inside the header ({header_len} bytes announced)")))?;
    let header = std::str::from_utf8(header).map_err(|_| bad("the header is not text".into()))?;
    let rows = parse_header(header).map_err(|m| bad(format!("header {:?}: {m}", header.trim_end())))?;
    let data = &bytes[header_start + header_len..];
    let want = rows.checked_mul(COLUMNS * I64_BYTES).ok_or_else(|| bad(format!("shape ({rows}, 2) is too large")))?;
    if data.len() != want {
        return Err(bad(format!(
            "the header announces {rows} rows ({want} bytes of data) but the file holds {} bytes of data (truncated or padded)",
            data.len()
        )));
    }
    Ok(data
        .chunks_exact(COLUMNS * I64_BYTES)
        .map(|row| {
            let v = |k: usize| {
                let mut b = [0u8; I64_BYTES];
                b.copy_from_slice(&row[k * I64_BYTES..(k + 1) * I64_BYTES]);
                i64::from_le_bytes(b)
            };
            [v(0), v(1)]
        })
        .collect())
}

/// Checks the header dict and returns the number of rows. Accepts exactly the keys `descr`
/// (`'<i8'`), `fortran_order` (`False`) and `shape` (`(n, 2)`), in any order.
fn parse_header(header: &str) -> std::result::Result<usize, String> {
    let body = header.trim_end_matches(['\n', ' ', '\0']).trim();
    let body = body
        .strip_prefix('{')
        .and_then(|b| b.strip_suffix('}'))
        .ok_or("the header is not a Python dict literal {...}")?;
    let (mut descr, mut fortran, mut shape) = (None, None, None);
    for item in split_top_level(body) {
        let item = item.trim();
        if item.is_empty() {
            continue;
        }
        let (key, value) = item.split_once(':').ok_or_else(|| format!("entry {item:?} has no ':'"))?;
        let key = unquote(key.trim()).ok_or_else(|| format!("key {key:?} is not a quoted string"))?;
        let value = value.trim();
        let slot = match key {
            "descr" => &mut descr,
            "fortran_order" => &mut fortran,
            "shape" => &mut shape,
            other => return Err(format!("unknown key {other:?}")),
        };
        if slot.replace(value).is_some() {
            return Err(format!("key {key:?} appears twice"));
        }
    }
    let descr = descr.ok_or("no 'descr' key")?;
    match unquote(descr) {
        Some("<i8") => {}
        _ => return Err(format!("dtype {descr} is not supported: only little-endian int64 ('<i8') is")),
    }
    match fortran.ok_or("no 'fortran_order' key")? {
        "False" => {}
        v => return Err(format!("fortran_order {v}: only C order (False) is supported")),
    }
    let shape = shape.ok_or("no 'shape' key")?;
    let dims = shape
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or_else(|| format!("shape {shape} is not a tuple"))?;
    let dims: Vec<&str> = dims.split(',').map(str::trim).filter(|d| !d.is_empty()).collect();
    match dims.as_slice() {
        [rows, "2"] => rows.parse::<usize>().map_err(|_| format!("shape {shape}: {rows:?} is not a row count")),
        _ => Err(format!("shape {shape}: only 2-column arrays (n, 2) are supported")),
    }
}

/// Splits a dict body at the commas outside parentheses and quotes.
fn split_top_level(body: &str) -> Vec<&str> {
    let (mut out, mut depth, mut quote, mut from) = (Vec::new(), 0i32, None, 0);
    for (i, c) in body.char_indices() {
        match (quote, c) {
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            (None, '\'' | '"') => quote = Some(c),
            (None, '(') => depth += 1,
            (None, ')') => depth -= 1,
            (None, ',') if depth == 0 => {
                out.push(&body[from..i]);
                from = i + 1;
            }
            _ => {}
        }
    }
    out.push(&body[from..]);
    out
}

/// The text inside matching single or double quotes.
fn unquote(s: &str) -> Option<&str> {
    s.strip_prefix('\'')
        .and_then(|s| s.strip_suffix('\''))
        .or_else(|| s.strip_prefix('"').and_then(|s| s.strip_suffix('"')))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A version-1 file as numpy writes it.
    pub(crate) fn npy(header: &str, data: &[i64]) -> Vec<u8> {
        let mut h = header.to_string();
        while !(MAGIC.len() + 4 + h.len() + 1).is_multiple_of(64) {
            h.push(' ');
        }
        h.push('\n');
        let mut out = MAGIC.to_vec();
        out.extend_from_slice(&[1, 0]);
        out.extend_from_slice(&(h.len() as u16).to_le_bytes());
        out.extend_from_slice(h.as_bytes());
        for v in data {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out
    }

    #[test]
    fn reads_a_numpy_written_array() {
        let bytes = npy("{'descr': '<i8', 'fortran_order': False, 'shape': (2, 2), }", &[26, 0, -3, 7]);
        assert_eq!(parse_cells(&bytes, Path::new("p.npy")).unwrap(), vec![[26, 0], [-3, 7]]);
        let empty = npy("{'descr': '<i8', 'fortran_order': False, 'shape': (0, 2), }", &[]);
        assert!(parse_cells(&empty, Path::new("p.npy")).unwrap().is_empty());
    }

    #[test]
    fn refuses_other_layouts() {
        let p = Path::new("p.npy");
        for (header, data, needle) in [
            ("{'descr': '<f8', 'fortran_order': False, 'shape': (1, 2), }", vec![1, 2], "dtype"),
            ("{'descr': '>i8', 'fortran_order': False, 'shape': (1, 2), }", vec![1, 2], "dtype"),
            ("{'descr': '<i8', 'fortran_order': True, 'shape': (1, 2), }", vec![1, 2], "fortran_order"),
            ("{'descr': '<i8', 'fortran_order': False, 'shape': (1, 3), }", vec![1, 2, 3], "2-column"),
            ("{'descr': '<i8', 'fortran_order': False, 'shape': (2,), }", vec![1, 2], "2-column"),
            ("{'descr': '<i8', 'fortran_order': False, 'shape': (2, 2), }", vec![1, 2, 3], "truncated"),
            ("{'descr': '<i8', 'shape': (1, 2), }", vec![1, 2], "fortran_order"),
            ("not a dict", vec![], "dict"),
        ] {
            let err = parse_cells(&npy(header, &data), p).unwrap_err().to_string();
            assert!(err.contains(needle) && err.contains("p.npy"), "{header}: {err}");
        }
        let mut huge = MAGIC.to_vec();
        huge.extend_from_slice(&[2, 0]);
        huge.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_cells(&huge, p).unwrap_err().to_string().contains("header is"));
        assert!(parse_cells(b"PK\x03\x04", p).unwrap_err().to_string().contains("magic"));
        let good = npy("{'descr': '<i8', 'fortran_order': False, 'shape': (1, 2), }", &[1, 2]);
        for cut in 0..good.len() {
            assert!(parse_cells(&good[..cut], p).is_err(), "cut at {cut}");
        }
    }
}
