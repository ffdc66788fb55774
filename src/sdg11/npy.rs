//! Reading one `.npy` file into f64 values, through `npyz`, with every defect turned into an
//! [`Sdg11Error`] that names the file.

use std::io::Cursor;
use std::path::Path;

use npyz::{DType, NpyFile, NpyHeader, Order, TypeChar};

use super::error::Sdg11Error;

/// A numeric array read from a `.npy` file, values in C (row-major) order whatever the file's order.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    pub shape: Vec<usize>,
    pub data: Vec<f64>,
}

const MAGIC: &[u8] = b"\x93NUMPY";

/// The deepest bracket nesting a header may have. A numeric array's header nests two deep (the dict and
/// the shape's tuple), a structured dtype's four; npyz's parser takes time exponential in the depth (16
/// levels took 14 s, 36 did not finish), so deeper headers are refused before it sees them.
const MAX_NESTING: usize = 4;

/// Parsed headers of the last file, reused when the next file's header bytes are identical (as they are
/// for every frame file of a tree): parsing the header text is most of the cost of a small file.
#[derive(Default)]
pub struct HeaderCache {
    last: Option<(Vec<u8>, NpyHeader)>,
}

/// Read `path`; errors name `rel` (the path relative to the data root).
pub fn read_npy(path: &Path, rel: &str) -> Result<NpyArray, Sdg11Error> {
    read_npy_cached(path, rel, &mut HeaderCache::default())
}

/// [`read_npy`] reusing the header parsed for the previous file when the bytes are the same.
pub fn read_npy_cached(path: &Path, rel: &str, cache: &mut HeaderCache) -> Result<NpyArray, Sdg11Error> {
    let bytes = std::fs::read(path).map_err(|source| Sdg11Error::Io {
        path: rel.to_string(),
        source,
    })?;
    parse_npy_cached(&bytes, rel, cache)
}

/// Parse the bytes of a `.npy` file (float64 or float32, either endianness, format versions 1 to 3).
pub fn parse_npy(bytes: &[u8], rel: &str) -> Result<NpyArray, Sdg11Error> {
    parse_npy_cached(bytes, rel, &mut HeaderCache::default())
}

fn parse_header(raw: &[u8], rel: &str) -> Result<NpyHeader, Sdg11Error> {
    let path = || rel.to_string();
    // The text after magic, version and length (2 bytes in version 1, else 4; `check_preamble` read them).
    let text = raw
        .get(if raw.get(6) == Some(&1) { 10 } else { 12 }..)
        .unwrap_or_default();
    let depth = nesting(text);
    if depth > MAX_NESTING {
        return Err(Sdg11Error::BadHeader {
            path: path(),
            reason: format!(
                "its brackets nest {depth} deep; a numeric array's header nests at most {MAX_NESTING}"
            ),
        });
    }
    if shape_overflows(raw) {
        return Err(Sdg11Error::BadHeader {
            path: path(),
            reason: "the declared shape has more elements than fit in 64 bits".into(),
        });
    }
    // npyz does the parsing; the guards only make sure it sees a complete header whose element count it
    // can compute. Should it still panic on some header, that becomes an error too.
    match std::panic::catch_unwind(|| NpyHeader::from_reader(Cursor::new(raw))) {
        Ok(Ok(h)) => Ok(h),
        Ok(Err(e)) => {
            let reason = e.to_string();
            Err(if reason.contains("type string") {
                Sdg11Error::Dtype {
                    path: path(),
                    found: reason,
                }
            } else {
                Sdg11Error::BadHeader { path: path(), reason }
            })
        }
        Err(_) => Err(Sdg11Error::BadHeader {
            path: path(),
            reason: "the declared shape overflows the element count".into(),
        }),
    }
}

/// [`parse_npy`] with a [`HeaderCache`].
pub fn parse_npy_cached(bytes: &[u8], rel: &str, cache: &mut HeaderCache) -> Result<NpyArray, Sdg11Error> {
    let path = || rel.to_string();
    if bytes.is_empty() {
        return Err(Sdg11Error::EmptyFile { path: path() });
    }
    let header_end = check_preamble(bytes, rel)?;
    let raw = &bytes[..header_end];
    let header = match &cache.last {
        Some((prev, h)) if prev.as_slice() == raw => h.clone(),
        _ => {
            let h = parse_header(raw, rel)?;
            cache.last = Some((raw.to_vec(), h.clone()));
            h
        }
    };

    let dtype = header.dtype();
    let (is_f32, dtype_name) = match &dtype {
        DType::Plain(ts) if ts.type_char() == TypeChar::Float && ts.size_field() == 8 => {
            (false, ts.to_string())
        }
        DType::Plain(ts) if ts.type_char() == TypeChar::Float && ts.size_field() == 4 => {
            (true, ts.to_string())
        }
        other => {
            return Err(Sdg11Error::Dtype {
                path: path(),
                found: other.descr(),
            });
        }
    };
    let shape64 = header.shape().to_vec();
    let item = if is_f32 { 4u64 } else { 8 };
    let n = shape64.iter().try_fold(1u64, |acc, d| acc.checked_mul(*d));
    let expected = n.and_then(|n| n.checked_mul(item));
    let found = (bytes.len() - header_end) as u64;
    let Some(expected) = expected else {
        return Err(Sdg11Error::SizeMismatch {
            path: path(),
            shape: shape64,
            dtype: dtype_name,
            expected: u64::MAX,
            found,
        });
    };
    if found < expected {
        return Err(Sdg11Error::Truncated {
            path: path(),
            what: "the data the header declares",
            expected: header_end as u64 + expected,
            found: bytes.len() as u64,
        });
    }
    if found > expected {
        return Err(Sdg11Error::SizeMismatch {
            path: path(),
            shape: shape64,
            dtype: dtype_name,
            expected,
            found,
        });
    }

    let order = header.order();
    let file = NpyFile::with_header(header, &bytes[header_end..]);
    let read = if is_f32 {
        file.into_vec::<f32>()
            .map(|v| v.into_iter().map(f64::from).collect())
    } else {
        file.into_vec::<f64>()
    };
    let data = read.map_err(|e| Sdg11Error::BadHeader {
        path: path(),
        reason: e.to_string(),
    })?;
    let shape: Vec<usize> = shape64.iter().map(|d| *d as usize).collect();
    let data = if order == Order::Fortran && shape.len() > 1 {
        to_c_order(&shape, data)
    } else {
        data
    };
    Ok(NpyArray { shape, data })
}

/// Check the fixed preamble (magic, version, header length) so that a file cut inside its header is
/// reported as truncated, and a lying header length never makes anyone allocate for it.
/// Returns the offset where the data starts.
fn check_preamble(bytes: &[u8], rel: &str) -> Result<usize, Sdg11Error> {
    let path = || rel.to_string();
    let head = &bytes[..bytes.len().min(MAGIC.len())];
    if head != &MAGIC[..head.len()] {
        return Err(Sdg11Error::NotNpy {
            path: path(),
            reason: "the magic string \\x93NUMPY is missing".into(),
        });
    }
    let truncated = |expected: usize| Sdg11Error::Truncated {
        path: path(),
        what: "the .npy header",
        expected: expected as u64,
        found: bytes.len() as u64,
    };
    if bytes.len() < 8 {
        return Err(truncated(10));
    }
    let (len_bytes, prefix) = match bytes[6] {
        1 => (2, 10),
        2 | 3 => (4, 12),
        v => {
            return Err(Sdg11Error::BadHeader {
                path: path(),
                reason: format!("format version {v}.{}; expected 1.0, 2.0 or 3.0", bytes[7]),
            });
        }
    };
    if bytes.len() < prefix {
        return Err(truncated(prefix));
    }
    let header_len = if len_bytes == 2 {
        u16::from_le_bytes([bytes[8], bytes[9]]) as usize
    } else {
        u32::from_le_bytes([bytes[8], bytes[9], bytes[10], bytes[11]]) as usize
    };
    let end = prefix + header_len;
    if bytes.len() < end {
        return Err(truncated(end));
    }
    Ok(end)
}

/// How deep `(`, `[` and `{` nest in the header text (quotes not considered: a numeric array's header
/// has no brackets inside its strings).
fn nesting(text: &[u8]) -> usize {
    let (mut depth, mut deepest) = (0usize, 0usize);
    for b in text {
        match b {
            b'(' | b'[' | b'{' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            b')' | b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    deepest
}

/// Whether the header's `'shape': (..)` multiplies out past u64, which npyz does not check. Only a guard:
/// when the text is not found or not plain integers, npyz's own parsing reports the problem.
fn shape_overflows(header: &[u8]) -> bool {
    let text = String::from_utf8_lossy(header);
    let Some(at) = text.find("'shape'") else {
        return false;
    };
    let rest = &text[at..];
    let (Some(open), Some(close)) = (rest.find('('), rest.find(')')) else {
        return false;
    };
    if close < open {
        return false;
    }
    let mut n: u64 = 1;
    for dim in rest[open + 1..close]
        .split(',')
        .map(str::trim)
        .filter(|d| !d.is_empty())
    {
        if !dim.bytes().all(|b| b.is_ascii_digit()) {
            return false;
        }
        match dim.parse::<u64>().ok().and_then(|d| n.checked_mul(d)) {
            Some(m) => n = m,
            None => return true,
        }
    }
    false
}

/// Reorder Fortran-order (column-major) data to C order.
fn to_c_order(shape: &[usize], data: Vec<f64>) -> Vec<f64> {
    let n = data.len();
    let mut out = vec![0.0; n];
    // Fortran strides: axis 0 fastest.
    let mut f_strides = vec![1usize; shape.len()];
    for k in 1..shape.len() {
        f_strides[k] = f_strides[k - 1] * shape[k - 1];
    }
    let mut idx = vec![0usize; shape.len()];
    for slot in out.iter_mut() {
        let src: usize = idx.iter().zip(&f_strides).map(|(i, s)| i * s).sum();
        *slot = data[src];
        // Advance the C-order multi-index (last axis fastest).
        for k in (0..shape.len()).rev() {
            idx[k] += 1;
            if idx[k] < shape[k] {
                break;
            }
            idx[k] = 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header_bytes(version: u8, dict: &str) -> Vec<u8> {
        let prefix = if version == 1 { 10 } else { 12 };
        let mut text = dict.as_bytes().to_vec();
        while !(prefix + text.len() + 1).is_multiple_of(64) {
            text.push(b' ');
        }
        text.push(b'\n');
        let mut out = MAGIC.to_vec();
        out.extend([version, 0]);
        if version == 1 {
            out.extend((text.len() as u16).to_le_bytes());
        } else {
            out.extend((text.len() as u32).to_le_bytes());
        }
        out.extend(text);
        out
    }

    fn f64_file(version: u8, descr: &str, shape: &str, values: &[f64], big: bool) -> Vec<u8> {
        let mut b = header_bytes(
            version,
            &format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': {shape}, }}"),
        );
        for v in values {
            b.extend(if big { v.to_be_bytes() } else { v.to_le_bytes() });
        }
        b
    }

    #[test]
    fn reads_all_versions_and_endianness() {
        let vals = [0.5, -1.25, 3.0];
        for version in [1, 2, 3] {
            let a = parse_npy(&f64_file(version, "<f8", "(3,)", &vals, false), "x.npy").unwrap();
            assert_eq!(
                a,
                NpyArray {
                    shape: vec![3],
                    data: vals.to_vec()
                }
            );
            let b = parse_npy(&f64_file(version, ">f8", "(3,)", &vals, true), "x.npy").unwrap();
            assert_eq!(b.data, vals);
        }
    }

    #[test]
    fn reads_float32() {
        let mut b = header_bytes(1, "{'descr': '>f4', 'fortran_order': False, 'shape': (2,), }");
        b.extend(1.5f32.to_be_bytes());
        b.extend((-2.0f32).to_be_bytes());
        assert_eq!(parse_npy(&b, "x.npy").unwrap().data, [1.5, -2.0]);
    }

    #[test]
    fn fortran_order_becomes_c_order() {
        // [[1,2,3],[4,5,6]] stored column-major: 1,4,2,5,3,6.
        let mut b = header_bytes(1, "{'descr': '<f8', 'fortran_order': True, 'shape': (2, 3), }");
        for v in [1.0f64, 4.0, 2.0, 5.0, 3.0, 6.0] {
            b.extend(v.to_le_bytes());
        }
        let a = parse_npy(&b, "x.npy").unwrap();
        assert_eq!(a.shape, [2, 3]);
        assert_eq!(a.data, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    }

    #[test]
    fn header_cache_only_reuses_identical_headers() {
        let mut cache = HeaderCache::default();
        let a = f64_file(1, "<f8", "(3,)", &[1.0, 2.0, 3.0], false);
        let b = f64_file(1, ">f8", "(2,)", &[4.0, 5.0], true);
        assert_eq!(
            parse_npy_cached(&a, "a", &mut cache).unwrap().data,
            [1.0, 2.0, 3.0]
        );
        assert_eq!(parse_npy_cached(&b, "b", &mut cache).unwrap().data, [4.0, 5.0]);
        assert_eq!(parse_npy_cached(&b, "b", &mut cache).unwrap().data, [4.0, 5.0]);
        // Same header, cut data: still an error.
        assert!(matches!(
            parse_npy_cached(&b[..b.len() - 1], "b", &mut cache),
            Err(Sdg11Error::Truncated { .. })
        ));
    }

    /// Found by the `npy_frame` fuzz target: npyz's header parser takes time exponential in the bracket
    /// nesting, and this 193-byte file (36 nested lists) did not finish in minutes.
    const DEEP_HEADER: &[u8] = b"\x93NUMPY\x03\x00t\x00\x00\x00{'descr':[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[ '<f8', \
        'fortran_order\x00r }    , 'shape': (225,), }     ]]]]]]]]]]]]]]]]]]                        \x18              \
        %           \n\xb6\x02\x80\xe7p4\xe9\xa5\xea\x96\xbf";

    #[test]
    fn deeply_nested_headers_are_refused_before_parsing() {
        assert_eq!(DEEP_HEADER.len(), 193);
        let e = parse_npy(DEEP_HEADER, "deep.npy").unwrap_err();
        assert!(matches!(e, Sdg11Error::BadHeader { .. }), "{e}");
        assert!(
            e.to_string().contains("deep.npy") && e.to_string().contains("nest"),
            "{e}"
        );
        let deeper = header_bytes(
            2,
            &format!(
                "{{'descr': {}'<f8'{}, 'shape': (3,), }}",
                "(".repeat(200),
                ")".repeat(200)
            ),
        );
        assert!(matches!(
            parse_npy(&deeper, "d.npy"),
            Err(Sdg11Error::BadHeader { .. })
        ));
        // A structured dtype nests four deep: still parsed, and refused for its dtype.
        let mut structured = header_bytes(
            1,
            "{'descr': [('x', '<f8', (2,))], 'fortran_order': False, 'shape': (1,), }",
        );
        structured.extend([0u8; 16]);
        let e = parse_npy(&structured, "s.npy").unwrap_err();
        assert!(matches!(e, Sdg11Error::Dtype { .. }), "{e}");
    }

    #[test]
    fn defects_are_errors() {
        let good = f64_file(1, "<f8", "(3,)", &[1.0, 2.0, 3.0], false);
        assert!(matches!(
            parse_npy(&[], "e.npy"),
            Err(Sdg11Error::EmptyFile { .. })
        ));
        assert!(matches!(
            parse_npy(b"hello world", "e.npy"),
            Err(Sdg11Error::NotNpy { .. })
        ));
        // Cut inside the magic, the preamble, the header and the data.
        for cut in [3, 9, 40, good.len() - 5] {
            let e = parse_npy(&good[..cut], "t.npy").unwrap_err();
            assert!(matches!(e, Sdg11Error::Truncated { .. }), "cut {cut}: {e}");
            assert!(e.to_string().starts_with("t.npy: truncated"), "{e}");
        }
        let mut long = good.clone();
        long.extend(4.0f64.to_le_bytes());
        assert!(matches!(
            parse_npy(&long, "l.npy"),
            Err(Sdg11Error::SizeMismatch {
                expected: 24,
                found: 32,
                ..
            })
        ));
        let int = f64_file(1, "<i8", "(3,)", &[0.0; 3], false);
        assert!(matches!(parse_npy(&int, "i.npy"), Err(Sdg11Error::Dtype { .. })));
        let cplx = f64_file(1, "<c16", "(1,)", &[0.0; 2], false);
        assert!(matches!(parse_npy(&cplx, "c.npy"), Err(Sdg11Error::Dtype { .. })));
        let obj = f64_file(1, "|O", "(1,)", &[0.0], false);
        assert!(
            matches!(parse_npy(&obj, "o.npy"), Err(Sdg11Error::Dtype { .. })),
            "{:?}",
            parse_npy(&obj, "o.npy")
        );
        let huge = f64_file(1, "<f8", "(4294967296, 4294967296, 16)", &[0.0], false);
        let e = parse_npy(&huge, "h.npy").unwrap_err();
        assert!(
            matches!(e, Sdg11Error::BadHeader { .. } | Sdg11Error::SizeMismatch { .. }),
            "{e}"
        );
        let mut v9 = good.clone();
        v9[6] = 9;
        assert!(matches!(
            parse_npy(&v9, "v.npy"),
            Err(Sdg11Error::BadHeader { .. })
        ));
        let garbage = header_bytes(1, "{'descr': '<f8', 'shape': (3,), }");
        assert!(matches!(
            parse_npy(&garbage, "g.npy"),
            Err(Sdg11Error::BadHeader { .. })
        ));
    }
}
