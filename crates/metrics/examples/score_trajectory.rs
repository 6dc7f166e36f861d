//! Scores a predicted KITTI trajectory with kitti-odom-eval's metrics and the Umeyama Sim(3) ("7dof")
//! alignment: kitti-odom-eval's own example prediction for sequence 09 (`result/example_0/09.txt`)
//! against the ground truth, both under `tests/data/kitti`.
//!
//! Run: `cargo run --release -p fogvo-metrics --example score_trajectory [GT.txt PRED.txt]`.
//!
//! What to check: on the default files the five numbers equal those kitti-odom-eval prints for them
//! (shown beside, from its run on the same files), to about 1e-12.

use std::path::{Path, PathBuf};

use fogvo_metrics::odometry::{Alignment, evaluate_trajectory};
use fogvo_metrics::poses::read_kitti_poses;

/// kitti-odom-eval's printed values for `09.txt --align 7dof`: t_err %, r_err deg/100 m, ATE m, RPE m, RPE deg.
const KITTI_ODOM_EVAL_09: [f64; 5] = [
    2.884112511407129,
    0.24905618674615418,
    8.38661922878607,
    0.34341307706920193,
    0.0633886066529585,
];

fn main() -> fogvo_metrics::Result<()> {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/kitti");
    let args: Vec<PathBuf> = std::env::args().skip(1).map(PathBuf::from).collect();
    let (gt, pred, reference) = match args.as_slice() {
        [gt, pred] => (gt.clone(), pred.clone(), None),
        _ => (
            data.join("odometry/poses/09.txt"),
            data.join("kitti_odom_eval_example_0/09.txt"),
            Some(KITTI_ODOM_EVAL_09),
        ),
    };
    let eval = evaluate_trajectory(
        &read_kitti_poses(&gt)?,
        &read_kitti_poses(&pred)?,
        Alignment::SevenDof,
    )?;
    let m = eval.metrics;
    println!(
        "{} against {}, 7dof alignment:",
        pred.display(),
        gt.display()
    );
    let ours = [
        m.t_err_pct.unwrap_or(f64::NAN),
        m.r_err_deg_per_100m.unwrap_or(f64::NAN),
        m.ate_m,
        m.rpe_m,
        m.rpe_deg,
    ];
    let names = [
        "t_err (%)",
        "r_err (deg/100 m)",
        "ATE (m)",
        "RPE (m)",
        "RPE (deg)",
    ];
    for (i, (name, v)) in names.iter().zip(ours).enumerate() {
        match reference {
            Some(r) => println!(
                "  {name:<18} {v:>20.15}   kitti-odom-eval {:>20.15}   |diff| {:.1e}",
                r[i],
                (v - r[i]).abs()
            ),
            None => println!("  {name:<18} {v:>20.15}"),
        }
    }
    Ok(())
}
