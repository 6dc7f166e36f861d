//! Benchmarks of the fogvo-metrics kernels on real KITTI fixtures (`tests/data/kitti`).
//!
//! `cargo bench -p fogvo-metrics`: eval-traj on the full sequence 09 (parse both files + kitti-odom-eval
//! metrics, 7dof), the evaluation alone, SfMLearner 5-frame snippet generation for 09, and the depth errors
//! of 10 KITTI-sized (375x1242) images.

use std::hint::black_box;
use std::path::{Path, PathBuf};

use criterion::{Criterion, criterion_group, criterion_main};
use fogvo_metrics::depth::{DepthEvalConfig, DepthMap, depth_errors, mean_depth_errors};
use fogvo_metrics::odometry::{Alignment, evaluate_trajectory};
use fogvo_metrics::poses::{read_kitti_poses, read_times};
use fogvo_metrics::snippets::sfmlearner_gt_snippets;
use rand::{Rng, SeedableRng};

fn fixture(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/data/kitti")
        .join(rel)
}

fn bench(c: &mut Criterion) {
    let gt_path = fixture("odometry/poses/09.txt");
    let pred_path = fixture("kitti_odom_eval_example_0/09.txt");
    let times_path = fixture("odometry/times/09.txt");
    let (Ok(gt), Ok(pred), Ok(times)) = (
        read_kitti_poses(&gt_path),
        read_kitti_poses(&pred_path),
        read_times(&times_path),
    ) else {
        eprintln!("fixtures missing under {}", fixture("").display());
        return;
    };

    c.bench_function("eval_traj_seq09_read_and_eval_7dof", |b| {
        b.iter(|| {
            let gt = read_kitti_poses(black_box(&gt_path)).ok();
            let pred = read_kitti_poses(black_box(&pred_path)).ok();
            gt.zip(pred)
                .and_then(|(g, p)| evaluate_trajectory(&g, &p, Alignment::SevenDof).ok())
        })
    });
    c.bench_function("eval_traj_seq09_eval_only_7dof", |b| {
        b.iter(|| evaluate_trajectory(black_box(&gt), black_box(&pred), Alignment::SevenDof).ok())
    });
    c.bench_function("snippets_seq09_length5", |b| {
        b.iter(|| sfmlearner_gt_snippets(black_box(&gt), &times, &times_path, 5).ok())
    });

    let (w, h) = (1242, 375);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let pairs: Vec<(DepthMap, DepthMap)> = (0..10)
        .filter_map(|_| {
            // KITTI-like sparsity: about 5% of the pixels carry LiDAR depth.
            let g: Vec<f32> = (0..w * h)
                .map(|_| {
                    if rng.gen_bool(0.05) {
                        rng.gen_range(1.0f32..80.0)
                    } else {
                        0.0
                    }
                })
                .collect();
            let p: Vec<f32> = (0..w * h).map(|_| rng.gen_range(1.0f32..80.0)).collect();
            Some((DepthMap::new(w, h, g).ok()?, DepthMap::new(w, h, p).ok()?))
        })
        .collect();
    let config = DepthEvalConfig::default();
    c.bench_function("depth_errors_10_images_375x1242", |b| {
        b.iter(|| {
            let per: Vec<_> = pairs
                .iter()
                .filter_map(|(g, p)| depth_errors(g, p, &config, Path::new("bench")).ok())
                .collect();
            mean_depth_errors(&per).ok()
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);
