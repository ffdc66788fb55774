//! Every defect the reader knows, written as real files (raw bytes where a header must be broken) in
//! temporary trees: strict mode returns an error naming the file, lenient mode skips the clip and lists
//! it, and nothing panics.

use crate::sdg11_common;

use std::path::Path;

use diverlink::keypoints::Layout;
use diverlink::sdg11::{LengthPolicy, LoadOptions, Sdg11Error, load};
use sdg11_common::*;

fn strict() -> LoadOptions {
    LoadOptions::default()
}
fn lenient() -> LoadOptions {
    LoadOptions {
        lenient: true,
        ..LoadOptions::default()
    }
}

/// A good two-clip ASCEND tree with `bytes` as ASCEND/2/1.npy; returns the strict error.
fn broken_frame(bytes: &[u8]) -> (tempfile::TempDir, Sdg11Error) {
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 2, 4, Layout::Holistic);
    write_bytes(&tmp.path().join("ASCEND/2/1.npy"), bytes);
    let e = load(tmp.path(), &strict()).unwrap_err();
    (tmp, e)
}

fn assert_lenient_skips(root: &Path, path: &str, clips_left: usize) {
    let ds = load(root, &lenient()).unwrap_or_else(|e| panic!("lenient failed: {e}"));
    assert_eq!(ds.clips.len(), clips_left, "{:?}", ds.report.rejected);
    assert!(
        ds.report.rejected.iter().any(|r| r.path == path),
        "{path} not in {:?}",
        ds.report.rejected
    );
}

fn check_frame_defect(bytes: Vec<u8>, matches: fn(&Sdg11Error) -> bool, needle: &str) {
    let (tmp, e) = broken_frame(&bytes);
    assert!(matches(&e), "unexpected error kind: {e:?}");
    assert_eq!(e.path(), "ASCEND/2/1.npy");
    let msg = e.to_string();
    assert!(
        msg.starts_with("ASCEND/2/1.npy: ") && msg.contains(needle),
        "{msg}"
    );
    assert_lenient_skips(tmp.path(), "ASCEND/2/1.npy", 1);
}

fn good() -> Vec<u8> {
    npy_bytes(1, &dict("<f8", "(225,)"), &f64_le(&holistic(0)))
}

#[test]
fn empty_file() {
    check_frame_defect(
        Vec::new(),
        |e| matches!(e, Sdg11Error::EmptyFile { .. }),
        "empty file",
    );
}

#[test]
fn truncated_anywhere() {
    let g = good();
    for cut in [4, 9, 60, 127, 128, 1000, g.len() - 1] {
        check_frame_defect(
            g[..cut].to_vec(),
            |e| matches!(e, Sdg11Error::Truncated { .. }),
            "truncated",
        );
    }
}

#[test]
fn header_that_lies_about_the_size() {
    // Declares more than the file holds.
    let more = npy_bytes(1, &dict("<f8", "(300,)"), &f64_le(&holistic(0)));
    check_frame_defect(
        more,
        |e| matches!(e, Sdg11Error::Truncated { expected, .. } if *expected == 128 + 2400),
        "2528",
    );
    // Declares less than the file holds.
    let less = npy_bytes(1, &dict("<f8", "(126,)"), &f64_le(&holistic(0)));
    check_frame_defect(
        less,
        |e| {
            matches!(
                e,
                Sdg11Error::SizeMismatch {
                    expected: 1008,
                    found: 1800,
                    ..
                }
            )
        },
        "lies about the data size",
    );
    // A header length field pointing far past the end of the file.
    let mut huge_len = good();
    huge_len[8] = 0xff;
    huge_len[9] = 0xff;
    check_frame_defect(huge_len, |e| matches!(e, Sdg11Error::Truncated { .. }), "header");
    // Dimensions whose product overflows.
    let overflow = npy_bytes(
        1,
        &dict("<f8", "(18446744073709551615, 18446744073709551615)"),
        &[],
    );
    check_frame_defect(
        overflow,
        |e| matches!(e, Sdg11Error::BadHeader { .. } | Sdg11Error::SizeMismatch { .. }),
        "",
    );
}

#[test]
fn not_npy_and_bad_headers() {
    check_frame_defect(
        b"just some text, not numpy".to_vec(),
        |e| matches!(e, Sdg11Error::NotNpy { .. }),
        "magic",
    );
    let mut v9 = good();
    v9[6] = 9;
    check_frame_defect(v9, |e| matches!(e, Sdg11Error::BadHeader { .. }), "version 9");
    let no_shape = npy_bytes(
        1,
        "{'descr': '<f8', 'fortran_order': False, }",
        &f64_le(&holistic(0)),
    );
    check_frame_defect(no_shape, |e| matches!(e, Sdg11Error::BadHeader { .. }), "shape");
    let not_dict = npy_bytes(1, "[1, 2, 3]", &[]);
    check_frame_defect(not_dict, |e| matches!(e, Sdg11Error::BadHeader { .. }), "dict");
}

#[test]
fn wrong_dtypes() {
    let int = npy_bytes(1, &dict("<i4", "(225,)"), &[0u8; 900]);
    check_frame_defect(int, |e| matches!(e, Sdg11Error::Dtype { .. }), "expected float64");
    let cplx = npy_bytes(1, &dict("<c16", "(225,)"), &[0u8; 3600]);
    check_frame_defect(
        cplx,
        |e| matches!(e, Sdg11Error::Dtype { .. }),
        "expected float64",
    );
    let obj = npy_bytes(1, &dict("|O", "(225,)"), &[0u8; 16]);
    check_frame_defect(obj, |e| matches!(e, Sdg11Error::Dtype { .. }), "expected float64");
    let half = npy_bytes(1, &dict("<f2", "(225,)"), &[0u8; 450]);
    check_frame_defect(
        half,
        |e| matches!(e, Sdg11Error::Dtype { .. }),
        "expected float64",
    );
    let record = npy_bytes(
        1,
        "{'descr': [('x', '<f8')], 'fortran_order': False, 'shape': (225,), }",
        &[0u8; 1800],
    );
    check_frame_defect(
        record,
        |e| matches!(e, Sdg11Error::Dtype { .. }),
        "expected float64",
    );
}

#[test]
fn wrong_shapes() {
    let two_d = npy_bytes(1, &dict("<f8", "(15, 15)"), &f64_le(&holistic(0)));
    check_frame_defect(
        two_d,
        |e| matches!(e, Sdg11Error::Shape { .. }),
        "(225,) holistic or (126,) hands",
    );
    let short = npy_bytes(1, &dict("<f8", "(99,)"), &f64_le(&holistic(0)[..99]));
    check_frame_defect(short, |e| matches!(e, Sdg11Error::Shape { .. }), "shape [99]");
    let scalar = npy_bytes(1, &dict("<f8", "()"), &f64_le(&[1.0]));
    check_frame_defect(scalar, |e| matches!(e, Sdg11Error::Shape { .. }), "shape []");
}

#[test]
fn inf_and_partly_nan_values() {
    let mut v = holistic(0);
    v[3] = f64::NEG_INFINITY;
    check_frame_defect(
        npy_bytes(1, &dict("<f8", "(225,)"), &f64_le(&v)),
        |e| matches!(e, Sdg11Error::Frame { .. }),
        "infinite",
    );
    let mut v = holistic(0);
    v[200] = f64::NAN;
    check_frame_defect(
        npy_bytes(1, &dict("<f8", "(225,)"), &f64_le(&v)),
        |e| matches!(e, Sdg11Error::Frame { .. }),
        "right_hand has 1 NaN",
    );
}

#[test]
fn mixed_feature_sizes() {
    // Inside one clip.
    let hands_frame = npy_bytes(1, &dict("<f8", "(126,)"), &f64_le(&hands(0)));
    check_frame_defect(
        hands_frame,
        |e| matches!(e, Sdg11Error::MixedFeatureSize { .. }),
        "ASCEND/2/0.npy has 225",
    );
    // Across clips: the minority is named; lenient keeps the majority.
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 3, 2, Layout::Holistic);
    write_class(tmp.path(), "STOP", 1, 2, Layout::Hands);
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(
        matches!(
            e,
            Sdg11Error::MixedFeatureSize {
                expected: 225,
                found: 126,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(e.path(), "STOP/1/0.npy");
    assert!(e.to_string().contains("3 of 4 clips have 225"), "{e}");
    assert_lenient_skips(tmp.path(), "STOP/1/0.npy", 3);
    // The layout option overrides the majority.
    let hands_only = LoadOptions {
        layout: Some(Layout::Hands),
        lenient: true,
        ..strict()
    };
    let ds = load(tmp.path(), &hands_only).unwrap();
    assert_eq!(
        (ds.layout, ds.clips.len(), ds.report.rejected.len()),
        (Layout::Hands, 1, 3)
    );
}

#[test]
fn folder_defects() {
    // Unknown class folder: error listing the known names, or a warning under skip_unknown_classes.
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
    write_class(tmp.path(), "WAVE", 1, 2, Layout::Holistic);
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(matches!(e, Sdg11Error::UnknownClass { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.starts_with("WAVE: unknown class folder") && msg.contains("BUDDY_UP") && msg.contains("LEVEL"),
        "{msg}"
    );
    let skip = load(
        tmp.path(),
        &LoadOptions {
            skip_unknown_classes: true,
            ..strict()
        },
    )
    .unwrap();
    assert_eq!(skip.clips.len(), 1);
    assert!(skip.report.warnings.iter().any(|w| w.contains("WAVE")));

    // Empty class folder.
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
    std::fs::create_dir(tmp.path().join("LEVEL")).unwrap();
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(
        matches!(e, Sdg11Error::EmptyClass { .. }) && e.path() == "LEVEL",
        "{e}"
    );
    assert_lenient_skips(tmp.path(), "LEVEL", 1);

    // Sequence folders / files that are not numbers.
    for bad in ["abc", "1a", "-1", "seq_2"] {
        let tmp = tempfile::tempdir().unwrap();
        write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
        write_class(&tmp.path().join("ASCEND"), bad, 1, 2, Layout::Holistic);
        let e = load(tmp.path(), &strict()).unwrap_err();
        assert!(matches!(e, Sdg11Error::BadSequence { .. }), "{bad}: {e}");
        assert_eq!(e.path(), format!("ASCEND/{bad}"));
        assert_lenient_skips(tmp.path(), &format!("ASCEND/{bad}"), 1);
    }
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
    write_bytes(&tmp.path().join("ASCEND/notes.txt"), b"hello");
    assert!(matches!(
        load(tmp.path(), &strict()),
        Err(Sdg11Error::BadSequence { .. })
    ));

    // Frame file names.
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 2, 2, Layout::Holistic);
    write_bytes(&tmp.path().join("ASCEND/2/frame_x.npy"), &good());
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(
        matches!(e, Sdg11Error::BadFrameName { .. }) && e.path() == "ASCEND/2/frame_x.npy",
        "{e}"
    );
    assert_lenient_skips(tmp.path(), "ASCEND/2/frame_x.npy", 1);

    // The same frame number twice.
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
    write_bytes(&tmp.path().join("ASCEND/1/01.npy"), &good());
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(matches!(e, Sdg11Error::DuplicateFrame { frame: 1, .. }), "{e}");

    // An empty sequence folder.
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
    std::fs::create_dir(tmp.path().join("ASCEND/2")).unwrap();
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(
        matches!(e, Sdg11Error::EmptyClip { .. }) && e.path() == "ASCEND/2",
        "{e}"
    );

    // Nothing at all, and not a folder.
    let tmp = tempfile::tempdir().unwrap();
    assert!(matches!(
        load(tmp.path(), &strict()),
        Err(Sdg11Error::NoData { .. })
    ));
    let file = tmp.path().join("x.npy");
    write_bytes(&file, &good());
    assert!(matches!(
        load(&file, &strict()),
        Err(Sdg11Error::NotADirectory { .. })
    ));
}

#[test]
fn clip_array_defects() {
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
    // A (T, F) clip file that is one frame only.
    write_bytes(&tmp.path().join("ASCEND/2.npy"), &good());
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(
        matches!(e, Sdg11Error::Shape { .. }) && e.path() == "ASCEND/2.npy",
        "{e}"
    );
    assert!(e.to_string().contains("(T, 225)"), "{e}");
    // A bad row is named.
    let mut rows = holistic(0);
    let mut second = holistic(1);
    second[150] = f64::NAN;
    rows.extend(second);
    write_bytes(
        &tmp.path().join("ASCEND/2.npy"),
        &npy_bytes(1, &dict("<f8", "(2, 225)"), &f64_le(&rows)),
    );
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(e.to_string().starts_with("ASCEND/2.npy row 1: left_hand"), "{e}");
    assert_lenient_skips(tmp.path(), "ASCEND/2.npy", 1);
    // Crop policy refuses short clips.
    let tmp = tempfile::tempdir().unwrap();
    write_class(tmp.path(), "ASCEND", 1, 30, Layout::Holistic);
    let crop = LoadOptions {
        length_policy: LengthPolicy::Crop,
        ..strict()
    };
    let e = load(tmp.path(), &crop).unwrap_err();
    assert!(
        matches!(
            e,
            Sdg11Error::ClipTooShort {
                found: 30,
                expected: 60,
                ..
            }
        ),
        "{e}"
    );
}

#[test]
fn stream_and_manifest_defects() {
    use diverlink::sdg11::write::write_array_npy;
    let frames: Vec<_> = (0..50).map(frame).collect();
    let cases = [
        (
            "start,end,label\n0,10,ASCEND\n",
            "expected `start_frame,end_frame,label`",
        ),
        (
            "start_frame,end_frame,label\n0,10,WAVE\n",
            "label \"WAVE\" is not a class",
        ),
        (
            "start_frame,end_frame,label\n10,5,ASCEND\n",
            "must be below end_frame",
        ),
        (
            "start_frame,end_frame,label\n0,60,ASCEND\n",
            "past the recording's 50 frames",
        ),
        (
            "start_frame,end_frame,label\n0,20,ASCEND\n10,30,NONE\n",
            "overlaps",
        ),
        ("start_frame,end_frame,label\nx,20,ASCEND\n", "not a frame number"),
    ];
    for (csv, needle) in cases {
        let tmp = tempfile::tempdir().unwrap();
        write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
        std::fs::create_dir_all(tmp.path().join("streams")).unwrap();
        write_array_npy(&tmp.path().join("streams/a.npy"), &frames).unwrap();
        write_bytes(&tmp.path().join("streams/a.csv"), csv.as_bytes());
        let e = load(tmp.path(), &strict()).unwrap_err();
        assert!(
            matches!(e, Sdg11Error::Csv { .. }) && e.path() == "streams/a.csv",
            "{e}"
        );
        assert!(e.to_string().contains(needle), "{needle}: {e}");
        let ds = load(tmp.path(), &lenient()).unwrap();
        assert!(ds.recordings.is_empty() && ds.report.rejected[0].path == "streams/a.csv");
    }
    // A recording without its CSV.
    let tmp = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(tmp.path().join("streams")).unwrap();
    write_array_npy(&tmp.path().join("streams/b.npy"), &frames).unwrap();
    let e = load(tmp.path(), &strict()).unwrap_err();
    assert!(
        matches!(e, Sdg11Error::MissingCsv { .. }) && e.path() == "streams/b.npy",
        "{e}"
    );

    // A manifest with the wrong header, and one giving a clip two groups.
    for (text, needle) in [
        ("name,diver\nASCEND/1,a\n", "expected `clip,group`"),
        ("clip,group\nASCEND/1,a\nASCEND/1,b\n", "two groups"),
    ] {
        let tmp = tempfile::tempdir().unwrap();
        write_class(tmp.path(), "ASCEND", 1, 2, Layout::Holistic);
        write_bytes(&tmp.path().join("manifest.csv"), text.as_bytes());
        let e = load(tmp.path(), &strict()).unwrap_err();
        assert!(
            e.path() == "manifest.csv" && e.to_string().contains(needle),
            "{e}"
        );
        let ds = load(tmp.path(), &lenient()).unwrap();
        assert_eq!(ds.clips.len(), 1);
        assert!(ds.clips[0].group.is_none());
    }
}

mod never_panics {
    use super::*;
    use diverlink::sdg11::npy::parse_npy;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        #[test]
        fn random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
            prop_assert!(parse_npy(&bytes, "r.npy").is_err() || bytes.starts_with(b"\x93NUMPY"));
        }

        #[test]
        fn magic_then_garbage(rest in proptest::collection::vec(any::<u8>(), 0..300)) {
            let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
            bytes.extend(rest);
            let _ = parse_npy(&bytes, "g.npy");
        }

        #[test]
        fn a_valid_file_corrupted_and_cut(pos in 0usize..1928, byte in any::<u8>(), cut in 1usize..1929) {
            let mut g = good();
            g[pos] = byte;
            g.truncate(cut);
            if let Ok(a) = parse_npy(&g, "c.npy") {
                // Whatever still parses holds exactly the values its header declares.
                prop_assert_eq!(a.data.len(), a.shape.iter().product::<usize>());
            }
        }
    }
}
