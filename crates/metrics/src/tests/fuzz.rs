//! Fuzzing of the text parsers (KITTI poses, TUM snippet files, `times.txt`) with proptest: arbitrary
//! bytes and mutations of valid files, a fixed number of cases, and no panic allowed. Whatever
//! parses must hold only finite values, and a KITTI trajectory must survive the rotation check
//! without a panic either way.

use std::path::Path;

use proptest::prelude::*;

use crate::poses::{ROTATION_TOLERANCE, parse_kitti_poses, parse_times, parse_tum};
use crate::snippets::snippet_ate;

/// Cases per parser and strategy (x 2 strategies x 3 parsers = the count in docs/RELIABILITY.md).
const CASES: u32 = 400;

const VALID_KITTI: &str = "1 0 0 0 0 1 0 0 0 0 1 0\n\
    9.999978e-01 5.272628e-04 -2.066935e-03 -4.690294e-02 -5.296506e-04 9.999992e-01 -1.154865e-03 -2.839928e-02 2.066324e-03 1.155958e-03 9.999971e-01 8.586941e-01\n\
    # comment\n\n1 0 0 1.5 0 1 0 0 0 0 1 2.0\n";
const VALID_TUM: &str = "0.000000 0 0 0 0 0 0 1\n0.103760 -0.01 0.002 0.85 0.0005 -0.001 0.0003 0.99999\n\
    0.207520, -0.02, 0.004, 1.70, 0.001, -0.002, 0.0006, 0.9999\n";
const VALID_TIMES: &str = "0.000000e+00\n1.037359e-01\n2.074719e-01\n\n3.112078e-01\n";

/// Tokens that parsers have historically choked on.
const NASTY: [&str; 16] = [
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e999",
    "-0",
    "0x10",
    "18446744073709551616",
    "#",
    ",",
    "\t",
    "\r\n",
    "\u{feff}",
    "\u{0}",
    "-",
    "1e-400",
];

/// A valid file with up to 8 edits: replace a byte, insert a nasty token, delete a span, or cut.
fn mutated(valid: &'static str) -> impl Strategy<Value = String> {
    let edit = (0u8..4, any::<usize>(), any::<u8>(), 0usize..NASTY.len());
    proptest::collection::vec(edit, 0..8).prop_map(move |edits| {
        let mut b: Vec<u8> = valid.as_bytes().to_vec();
        for (kind, at, byte, tok) in edits {
            let at = if b.is_empty() { 0 } else { at % b.len() };
            match kind {
                0 if !b.is_empty() => b[at] = byte,
                1 => {
                    let t = NASTY[tok].as_bytes();
                    b.splice(at..at, t.iter().copied());
                }
                2 => {
                    let end = (at + (byte as usize % 16)).min(b.len());
                    b.drain(at..end);
                }
                _ => b.truncate(at),
            }
        }
        String::from_utf8_lossy(&b).into_owned()
    })
}

fn arbitrary_text() -> impl Strategy<Value = String> {
    proptest::collection::vec(any::<u8>(), 0..300)
        .prop_map(|b| String::from_utf8_lossy(&b).into_owned())
}

fn check_kitti(text: &str) {
    if let Ok(t) = parse_kitti_poses(text, Path::new("fuzz.txt")) {
        assert!(!t.is_empty());
        assert!(
            t.entries
                .iter()
                .all(|e| e.pose.iter().all(|v| v.is_finite()))
        );
        let _ = t.check_rotations(ROTATION_TOLERANCE);
    }
}

fn check_tum(text: &str) {
    if let Ok(p) = parse_tum(text, Path::new("fuzz.txt")) {
        assert!(
            p.iter()
                .all(|q| q.time.is_finite() && q.translation.iter().all(|v| v.is_finite()))
        );
        // the snippet ATE of a file against itself never panics (it may be degenerate)
        let _ = snippet_ate(&p, &p, Path::new("fuzz.txt"));
    }
}

fn check_times(text: &str) {
    if let Ok(t) = parse_times(text, Path::new("fuzz.txt")) {
        assert!(t.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn the_valid_seeds_parse() {
    assert_eq!(
        parse_kitti_poses(VALID_KITTI, Path::new("k"))
            .unwrap()
            .len(),
        3
    );
    assert_eq!(parse_tum(VALID_TUM, Path::new("t")).unwrap().len(), 3);
    assert_eq!(parse_times(VALID_TIMES, Path::new("s")).unwrap().len(), 4);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: CASES, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn kitti_poses_never_panic_on_mutations(text in mutated(VALID_KITTI)) { check_kitti(&text); }
    #[test]
    fn kitti_poses_never_panic_on_bytes(text in arbitrary_text()) { check_kitti(&text); }
    #[test]
    fn tum_never_panics_on_mutations(text in mutated(VALID_TUM)) { check_tum(&text); }
    #[test]
    fn tum_never_panics_on_bytes(text in arbitrary_text()) { check_tum(&text); }
    #[test]
    fn times_never_panic_on_mutations(text in mutated(VALID_TIMES)) { check_times(&text); }
    #[test]
    fn times_never_panic_on_bytes(text in arbitrary_text()) { check_times(&text); }
}
