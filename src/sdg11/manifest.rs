//! `manifest.csv` at the data root: `clip,group`, mapping clips (`ASCEND/12`) to a diver or recording
//! day for grouped splits.

use std::collections::HashMap;
use std::path::Path;

use super::Clip;
use super::error::Sdg11Error;

/// The clip key a manifest row or a clip path is matched by: `/`-separated, without `.npy` or a
/// trailing slash.
fn key(path: &str) -> String {
    let p = path.trim().replace('\\', "/");
    let p = p.trim_end_matches('/');
    p.strip_suffix(".npy").unwrap_or(p).to_string()
}

/// Read a manifest: clip key -> group.
pub(super) fn read(path: &Path, rel: &str) -> Result<HashMap<String, String>, Sdg11Error> {
    let csv_err = |line: u64, reason: String| Sdg11Error::Csv {
        path: rel.to_string(),
        line,
        reason,
    };
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .from_path(path)
        .map_err(|e| csv_err(0, e.to_string()))?;
    let headers = reader.headers().map_err(|e| csv_err(1, e.to_string()))?.clone();
    if headers.iter().collect::<Vec<_>>() != ["clip", "group"] {
        return Err(csv_err(
            1,
            format!(
                "header {:?}; expected `clip,group`",
                headers.iter().collect::<Vec<_>>()
            ),
        ));
    }
    let mut groups = HashMap::new();
    for (i, rec) in reader.records().enumerate() {
        let line = i as u64 + 2;
        let rec = rec.map_err(|e| csv_err(line, e.to_string()))?;
        let (Some(clip), Some(group)) = (rec.get(0), rec.get(1)) else {
            return Err(csv_err(line, "expected two fields: clip,group".into()));
        };
        if clip.is_empty() || group.is_empty() {
            return Err(csv_err(line, "empty clip or group".into()));
        }
        if let Some(old) = groups.insert(key(clip), group.to_string())
            && old != group
        {
            return Err(csv_err(
                line,
                format!("clip {clip} is listed with two groups ({old} and {group})"),
            ));
        }
    }
    Ok(groups)
}

/// Give each clip its group; note manifest rows that match no clip.
pub(super) fn assign(groups: &HashMap<String, String>, clips: &mut [Clip], warnings: &mut Vec<String>) {
    let mut used = 0;
    let mut ungrouped = 0;
    for clip in clips.iter_mut() {
        clip.group = groups.get(&key(&clip.path)).cloned();
        match clip.group {
            Some(_) => used += 1,
            None => ungrouped += 1,
        }
    }
    if used < groups.len() {
        warnings.push(format!(
            "manifest.csv: {} row(s) name clips that were not loaded",
            groups.len() - used
        ));
    }
    if ungrouped > 0 {
        warnings.push(format!(
            "manifest.csv: {ungrouped} clip(s) are not listed and have no group"
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_normalise() {
        assert_eq!(key("ASCEND/12"), "ASCEND/12");
        assert_eq!(key(" ASCEND\\12.npy "), "ASCEND/12");
        assert_eq!(key("ASCEND/12/"), "ASCEND/12");
    }
}
