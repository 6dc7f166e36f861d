use proptest::prelude::*;
use tch::{Device, Kind, Tensor};

use super::{max_abs_diff, t64, values};
use crate::{MAX_DEPTH, MIN_DEPTH, WarpError, depth_to_disp, disp_to_depth};

#[test]
fn disp_to_depth_end_points_and_midpoint() {
    let s = t64(&[0.0, 1.0, 0.5], &[3]);
    let d = values(&disp_to_depth(&s, MIN_DEPTH, MAX_DEPTH).unwrap());
    let mid = 1.0 / (0.01 + (10.0 - 0.01) * 0.5);
    assert!(max_abs_diff(&d, &[100.0, 0.1, mid]) < 1e-12, "{d:?}");
}

#[test]
fn disp_to_depth_rejects_bad_ranges_and_integer_input() {
    let s = t64(&[0.5], &[1]);
    assert!(matches!(
        disp_to_depth(&s, 0.0, 100.0),
        Err(WarpError::InvalidValue {
            arg: "min_depth",
            ..
        })
    ));
    assert!(matches!(
        disp_to_depth(&s, 10.0, 1.0),
        Err(WarpError::InvalidValue {
            arg: "max_depth",
            ..
        })
    ));
    let i = Tensor::ones([2], (Kind::Int64, Device::Cpu));
    assert!(matches!(
        disp_to_depth(&i, MIN_DEPTH, MAX_DEPTH),
        Err(WarpError::Kind { arg: "disp", .. })
    ));
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn depth_is_monotone_in_range_and_inverts(s in prop::collection::vec(0.0f64..=1.0, 8)) {
        let mut s = s;
        s.sort_by(f64::total_cmp);
        let d = values(&disp_to_depth(&t64(&s, &[8]), MIN_DEPTH, MAX_DEPTH).unwrap());
        prop_assert!(d.windows(2).all(|w| w[1] <= w[0]));
        prop_assert!(d.iter().all(|&x| (MIN_DEPTH - 1e-12..=MAX_DEPTH + 1e-9).contains(&x)));
        let back = values(&depth_to_disp(&t64(&d, &[8]), MIN_DEPTH, MAX_DEPTH).unwrap());
        prop_assert!(max_abs_diff(&back, &s) < 1e-12);
    }
}
