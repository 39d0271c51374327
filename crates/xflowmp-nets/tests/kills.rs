//! A training run killed at any point of a checkpoint write leaves a consistent pair of
//! checkpoint and loss log; orphaned temporary files are removed; resuming without a
//! checkpoint says so.

use std::path::PathBuf;

use xflowmp_bridge::{Bridge, Method};
use xflowmp_motion::{diff::fill_derivatives, MotionBatch, MotionLayout, Task};
use xflowmp_nets::prelude::*;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("xflowmp-nets-kills-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn source(layout: MotionLayout) -> MemorySource {
    let (mut rows, mut tasks) = (Vec::new(), Vec::new());
    for i in 0..4 {
        let a = 0.2 + 0.1 * i as f32;
        let mut m = vec![0.0f32; layout.width()];
        for l in 0..layout.len {
            let u = l as f32 / (layout.len - 1) as f32;
            m[l * 6] = -a + 2.0 * a * u;
            m[l * 6 + 1] = a * (3.0 * u).sin();
        }
        fill_derivatives(&layout, &mut m).unwrap();
        tasks.push(Task::new(vec![-a, 0.0], vec![a, a * 3f32.sin()]).unwrap());
        rows.push(m);
    }
    MemorySource::new(MotionBatch::from_rows(layout, &rows).unwrap(), tasks).unwrap()
}

fn trainer(layout: MotionLayout) -> Trainer {
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    let cfg = TrainConfig {
        batch_size: 4,
        seed: 3,
        progress: false,
        checkpoint_every: 2,
        ..TrainConfig::default()
    };
    Trainer::new(&arch, Bridge::preset(Method::Fm), layout, None, cfg).unwrap()
}

/// A kill after the loss log is committed and before the checkpoint is (simulated by a
/// checkpoint write that fails there) keeps the previous checkpoint and a log holding all of
/// its rows; resuming gives the uninterrupted run's weights and its full log.
#[test]
fn a_kill_between_log_and_checkpoint_loses_no_row() {
    let layout = MotionLayout::new(8, 2).unwrap();
    let mut whole = trainer(layout);
    whole.train_until(&mut source(layout), 6, None).unwrap();

    let ckpt = tmp("run.ckpt.safetensors");
    let mut src = source(layout);
    let mut a = trainer(layout);
    a.train_until(&mut src, 4, Some(&ckpt)).unwrap();
    a.train_until(&mut src, 5, None).unwrap();
    // The checkpoint cannot be replaced (a non-empty directory in its place, the step-4 file
    // set aside): the write dies after the log.
    let aside = tmp("run.ckpt.safetensors.aside");
    std::fs::rename(&ckpt, &aside).unwrap();
    std::fs::create_dir_all(ckpt.join("blocker")).unwrap();
    assert!(a.save_checkpoint(&ckpt).is_err());
    std::fs::remove_dir_all(&ckpt).unwrap();
    std::fs::rename(&aside, &ckpt).unwrap();
    let csv = std::fs::read_to_string(Trainer::log_path(&ckpt)).unwrap();
    assert_eq!(csv.lines().count(), 1 + 5, "the log was committed first");
    drop(a);

    let mut b = Trainer::resume(&ckpt).unwrap();
    assert_eq!(b.step_count(), 4);
    assert_eq!(b.log().len(), 4, "rows past the checkpoint are dropped");
    b.train_until(&mut src, 6, Some(&ckpt)).unwrap();
    assert_eq!(b.model().field.params(), whole.model().field.params());
    assert_eq!(b.log().len(), 6);
    let csv = std::fs::read_to_string(Trainer::log_path(&ckpt)).unwrap();
    assert_eq!(csv.lines().count(), 1 + 6, "header + every step");
}

#[test]
fn orphaned_temporary_files_are_removed_and_a_missing_checkpoint_is_named() {
    let layout = MotionLayout::new(8, 2).unwrap();
    let ckpt = tmp("orphans.ckpt.safetensors");
    let log = Trainer::log_path(&ckpt);
    let orphans = [
        tmp(".orphans.ckpt.safetensors.4194305-0.tmp"),
        tmp(".orphans.ckpt.safetensors.loss.csv.4194306-3.tmp"),
    ];
    let keep = tmp("orphans.ckpt.safetensors.notes.txt");
    for p in orphans.iter().chain([&keep]) {
        std::fs::write(p, b"half a file").unwrap();
    }
    let mut t = trainer(layout);
    t.train_until(&mut source(layout), 2, Some(&ckpt)).unwrap();
    for p in &orphans {
        assert!(!p.exists(), "{} left behind", p.display());
    }
    assert!(keep.exists() && ckpt.exists() && log.exists());

    let missing = tmp("never-written.ckpt.safetensors");
    let e = Trainer::resume(&missing).err().expect("no checkpoint");
    assert!(matches!(e, NetError::NoCheckpoint { .. }), "{e}");
    assert!(e.to_string().contains("without --resume"), "{e}");
}
