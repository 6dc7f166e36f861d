//! Fuzzing of the app's text parsers: odometry `calib.txt`, `times.txt`, KITTI poses, raw
//! `timestamps.txt` and the training config. Each gets [`CASES`] inputs from a seeded generator
//! (arbitrary bytes, and valid files with random edits: byte changes, inserted nasty tokens, deleted
//! spans, cuts); none may panic, and whatever parses must hold what the parser promises.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::kitti::calib::OdometryCalib;
use crate::kitti::text::{parse_poses, parse_raw_timestamps, parse_times};
use crate::train::config::TrainConfig;

/// Inputs per parser (half arbitrary bytes, half mutated valid files).
pub const CASES: usize = 1000;

const VALID_CALIB: &str = "P0: 7.070912e+02 0 6.018873e+02 0 0 7.070912e+02 1.831104e+02 0 0 0 1 0\n\
    P1: 7.070912e+02 0 6.018873e+02 -3.798145e+02 0 7.070912e+02 1.831104e+02 0 0 0 1 0\n\
    P2 7.070912e+02 0 6.018873e+02 4.688783e+01 0 7.070912e+02 1.831104e+02 1.178601e-01 0 0 1 6.203223e-03\n\
    Tr: -1.857739e-03 -9.999659e-01 -8.039975e-03 -4.784430e-03 -6.481465e-04 8.041198e-03 -9.999675e-01 -7.337429e-02 9.999981e-01 -1.852395e-03 -6.630795e-04 -3.339968e-01\n";
const VALID_TIMES: &str = "0.000000e+00\n1.037359e-01\n2.074719e-01\n";
const VALID_POSES: &str = "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0.1 0 1 0 0 0 0 1 0.9\n";
const VALID_RAW: &str = "2011-09-26 13:02:25.964389445\n2011-09-26 13:02:26.068084525\n";

const NASTY: [&str; 18] = [
    "nan",
    "inf",
    "-inf",
    "1e999",
    "1e-400",
    "-0",
    "0x1f",
    "18446744073709551616",
    ":",
    "P2:",
    "Tr:",
    "\n",
    " ",
    "\t",
    "#",
    "\u{feff}",
    "= 0",
    "[run]",
];

/// A valid text with up to 8 random edits.
fn mutate(rng: &mut ChaCha8Rng, valid: &str) -> String {
    let mut b = valid.as_bytes().to_vec();
    for _ in 0..rng.gen_range(0..8) {
        let at = if b.is_empty() {
            0
        } else {
            rng.gen_range(0..b.len())
        };
        match rng.gen_range(0..4) {
            0 if !b.is_empty() => b[at] = rng.r#gen(),
            1 => {
                let t = NASTY[rng.gen_range(0..NASTY.len())].as_bytes();
                b.splice(at..at, t.iter().copied());
            }
            2 => {
                let end = (at + rng.gen_range(0..24)).min(b.len());
                b.drain(at..end);
            }
            _ => b.truncate(at),
        }
    }
    String::from_utf8_lossy(&b).into_owned()
}

fn arbitrary(rng: &mut ChaCha8Rng) -> String {
    let n = rng.gen_range(0..300);
    let b: Vec<u8> = (0..n).map(|_| rng.r#gen()).collect();
    String::from_utf8_lossy(&b).into_owned()
}

/// Runs `check` on [`CASES`] inputs derived from `valid`; a panic fails naming the input.
fn fuzz(seed: u64, valid: &str, check: impl Fn(&str)) -> usize {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for i in 0..CASES {
        let text = if i % 2 == 0 {
            arbitrary(&mut rng)
        } else {
            mutate(&mut rng, valid)
        };
        if catch_unwind(AssertUnwindSafe(|| check(&text))).is_err() {
            panic!("parser panicked on case {i}: {text:?}");
        }
    }
    CASES
}

#[test]
fn text_parsers_never_panic() {
    let p = Path::new("fuzz.txt");
    let mut n = 0;
    n += fuzz(1, VALID_CALIB, |t| {
        if let Ok(c) = OdometryCalib::parse(p, t) {
            assert!(c.p.iter().any(Option::is_some));
            for cam in 0..4 {
                let _ = c.intrinsics(cam);
            }
        }
    });
    n += fuzz(2, VALID_TIMES, |t| {
        if let Ok(v) = parse_times(t, p) {
            assert!(v.iter().all(|x| x.is_finite()));
        }
    });
    n += fuzz(3, VALID_POSES, |t| {
        if let Ok(v) = parse_poses(t, p) {
            assert!(v.iter().all(|m| m.iter().all(|x| x.is_finite())));
        }
    });
    n += fuzz(4, VALID_RAW, |t| {
        let _ = parse_raw_timestamps(t, p);
    });
    assert_eq!(n, 4 * CASES);
    // the seeds themselves parse
    assert!(OdometryCalib::parse(p, VALID_CALIB).unwrap().tr.is_some());
    assert_eq!(parse_times(VALID_TIMES, p).unwrap().len(), 3);
    assert_eq!(parse_poses(VALID_POSES, p).unwrap().len(), 2);
    assert_eq!(parse_raw_timestamps(VALID_RAW, p).unwrap().len(), 2);
}

#[test]
fn the_config_parser_never_panics_and_what_it_accepts_is_valid() {
    let demo = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/demo.toml"),
    )
    .unwrap();
    let mut accepted = 0;
    let cases = fuzz(5, &demo, |t| {
        if let Ok(cfg) = TrainConfig::from_toml_str(t) {
            cfg.validate().unwrap();
            // what is accepted round-trips through config.toml unchanged
            let again = TrainConfig::from_toml_str(&cfg.to_toml_string().unwrap()).unwrap();
            assert_eq!(again, cfg);
        }
    });
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    for i in 0..CASES {
        let t = if i % 2 == 0 {
            arbitrary(&mut rng)
        } else {
            mutate(&mut rng, &demo)
        };
        accepted += usize::from(TrainConfig::from_toml_str(&t).is_ok());
    }
    assert_eq!(cases, CASES);
    // some mutations (in comments, say) leave a valid config: the accepted branch is exercised
    assert!(accepted > 0);
}
