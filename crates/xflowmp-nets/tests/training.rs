//! Training behaviour: overfitting, reproducible resume, weights files and their errors.

use std::path::PathBuf;

use faer::Mat;
use xflowmp_bridge::{Bridge, Method};
use xflowmp_motion::{
    diff::fill_derivatives, ChannelScale, MotionBatch, MotionLayout, Normaliser, Task,
};
use xflowmp_nets::prelude::*;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("xflowmp-nets-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// `n` smooth 2-D motions (amplitude `amp`) from start to goal with a bump, and their tasks.
fn dataset(layout: MotionLayout, n: usize, amp: f32) -> MemorySource {
    let mut rows = Vec::new();
    let mut tasks = Vec::new();
    for i in 0..n {
        let a = (i as f32 + 1.0) / n as f32;
        let start = vec![-0.8 * amp * a, 0.5 * amp];
        let goal = vec![0.7 * amp, -0.6 * amp * a];
        let mut m = vec![0.0f32; layout.width()];
        for l in 0..layout.len {
            let u = l as f32 / (layout.len - 1) as f32;
            for j in 0..2 {
                let bump = amp * (1.0 - 2.0 * j as f32) * a * (std::f32::consts::PI * u).sin();
                m[l * 6 + j] = start[j] + (goal[j] - start[j]) * u + bump;
            }
        }
        fill_derivatives(&layout, &mut m).unwrap();
        // derivatives of normalised time grow with the bump; keep them O(amp)
        for l in 0..layout.len {
            for c in 2..6 {
                m[l * 6 + c] *= 0.1;
            }
        }
        rows.push(m);
        tasks.push(Task::new(start, goal).unwrap());
    }
    MemorySource::new(MotionBatch::from_rows(layout, &rows).unwrap(), tasks).unwrap()
}

fn quiet(seed: u64, batch: usize, lr: f64) -> TrainConfig {
    let mut c = TrainConfig {
        batch_size: batch,
        seed,
        progress: false,
        checkpoint_every: 0,
        ..TrainConfig::default()
    };
    c.adam.lr = lr;
    c
}

#[test]
fn tiny_net_overfits_a_handful_of_motions() {
    let layout = MotionLayout::new(16, 2).unwrap();
    let mut src = dataset(layout, 4, 3.0);
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    let mut tr = Trainer::new(
        &arch,
        Bridge::preset(Method::OtCfm),
        layout,
        None,
        quiet(1, 32, 1e-2),
    )
    .unwrap();
    tr.train_until(&mut src, 800, None).unwrap();
    let log = tr.log();
    let mean = |s: &[StepStats]| s.iter().map(|x| x.loss).sum::<f64>() / s.len() as f64;
    let (first, last) = (mean(&log[..10]), mean(&log[log.len() - 20..]));
    eprintln!("overfit: first-10 mean loss {first:.4}, last-20 mean loss {last:.4}");
    assert!(last * 10.0 < first, "loss fell only from {first} to {last}");
}

#[test]
fn resume_continues_exactly() {
    let layout = MotionLayout::new(8, 2).unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    let bridge = Bridge::preset(Method::XFlowMp); // Sinkhorn coupling + score network
    let cfg = quiet(5, 6, 1e-3);
    let mut a = Trainer::new(&arch, bridge, layout, None, cfg.clone()).unwrap();
    a.train_until(&mut dataset(layout, 5, 1.0), 8, None)
        .unwrap();

    let ckpt = tmp("resume.safetensors");
    let mut src = dataset(layout, 5, 1.0);
    let mut b = Trainer::new(&arch, bridge, layout, None, cfg).unwrap();
    b.train_until(&mut src, 4, Some(&ckpt)).unwrap();
    let first_leg_s = b.train_time_s();
    drop(b);
    let mut c = Trainer::resume(&ckpt).unwrap();
    assert_eq!(c.step_count(), 4);
    c.train_until(&mut src, 8, Some(&ckpt)).unwrap();
    // The resumed run's training time holds both legs: the first from the checkpoint's log
    // (throughput rounded to two decimals there), the second from its own steps.
    let second_leg_s: f64 = c.log()[4..].iter().map(|s| 6.0 / s.samples_per_s).sum();
    let both = c.train_time_s();
    assert!(first_leg_s > 0.0 && second_leg_s > 0.0);
    assert!(
        (both - (first_leg_s + second_leg_s)).abs() <= 1e-3 * both,
        "{both} s against {first_leg_s} + {second_leg_s} s"
    );

    let (ma, mc) = (a.model(), c.model());
    assert_eq!(
        ma.field.params(),
        mc.field.params(),
        "raw field weights differ"
    );
    assert_eq!(
        ma.score.as_ref().unwrap().params(),
        mc.score.as_ref().unwrap().params()
    );
    let (ea, ec) = (a.ema_model().unwrap(), c.ema_model().unwrap());
    assert_eq!(ea.field.params(), ec.field.params(), "EMA weights differ");
    let la: Vec<f64> = a.log().iter().map(|s| s.loss).collect();
    let lc: Vec<f64> = c.log().iter().map(|s| s.loss).collect();
    assert_eq!(la.len(), lc.len());
    for (x, y) in la.iter().zip(&lc) {
        // the log keeps 9 significant digits
        assert!((x - y).abs() <= 1e-7 * x.abs().max(1.0), "{x} vs {y}");
    }
    let csv = std::fs::read_to_string(Trainer::log_path(&ckpt)).unwrap();
    assert_eq!(csv.lines().count(), 9, "header + 8 steps");
    // the checkpoint is also a loadable model holding the EMA weights
    let m = Model::load(&ckpt).unwrap();
    assert_eq!(m.field.params(), ec.field.params());
}

#[test]
fn a_resumed_cooldown_reaches_rate_zero_and_then_leaves_the_weights_alone() {
    let layout = MotionLayout::new(8, 2).unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    let bridge = Bridge::preset(Method::XFlowMp);
    let ckpt = tmp("cooldown.safetensors");
    let mut src = dataset(layout, 5, 1.0);
    let mut a = Trainer::new(&arch, bridge, layout, None, quiet(3, 6, 1e-3)).unwrap();
    a.train_until(&mut src, 3, Some(&ckpt)).unwrap();
    assert_eq!(a.config().lr_schedule, LrSchedule::Constant);
    drop(a);
    // Cool down over steps 3..5: rates 1 · η, ½ η, then 0 for steps 5 and 6.
    let schedule = LrSchedule::Cooldown { from: 3, to: 5 };
    let mut b = Trainer::resume(&ckpt)
        .unwrap()
        .with_lr_schedule(schedule)
        .unwrap();
    b.train_until(&mut src, 4, None).unwrap();
    let after_4 = b.model().field.params().to_vec();
    b.train_until(&mut src, 5, Some(&ckpt)).unwrap();
    let after_5 = b.model().field.params().to_vec();
    assert_ne!(after_4, after_5, "step 5 runs at η/2");
    drop(b);
    // The schedule is in the checkpoint: resuming again keeps rate 0.
    let mut c = Trainer::resume(&ckpt).unwrap();
    assert_eq!(c.config().lr_schedule, schedule);
    c.train_until(&mut src, 7, None).unwrap();
    assert_eq!(
        c.model().field.params(),
        &after_5[..],
        "rate 0 moved the weights"
    );
    assert!(Trainer::resume(&ckpt)
        .unwrap()
        .with_lr_schedule(LrSchedule::Cooldown { from: 9, to: 9 })
        .is_err());
}

fn sample_model() -> Model {
    let layout = MotionLayout::new(16, 2).unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 4);
    Model {
        field: Network::new(&arch, 1).unwrap(),
        score: Some(Network::new(&arch, 2).unwrap()),
        bridge: Bridge::preset(Method::XFlowMp),
        layout,
        space: xflowmp_motion::MotionSpace::Grid,
        normaliser: Some(Normaliser::from_bounds(&[-1.0, -2.0], &[1.0, 2.0], 3.0).unwrap()),
        channel_scale: ChannelScale {
            scale: [1.0, 2.5, 17.0],
        },
        info: [(
            "xflowmp.training".to_string(),
            r#"{"steps":3,"seed":0}"#.to_string(),
        )]
        .into_iter()
        .collect(),
    }
}

#[test]
fn info_keys_of_the_format_itself_are_refused() {
    let mut m = sample_model();
    m.info.insert("xflowmp.bridge".into(), "{}".into());
    assert!(matches!(
        m.save(&tmp("bad-info.safetensors")),
        Err(NetError::Metadata { .. })
    ));
}

#[test]
fn save_load_round_trip_is_bit_exact() {
    let m = sample_model();
    let p = tmp("model.safetensors");
    m.save(&p).unwrap();
    let back = Model::load(&p).unwrap();
    assert_eq!(back.channel_scale, m.channel_scale);
    assert_eq!(back.bridge, m.bridge);
    assert_eq!(back.layout, m.layout);
    assert_eq!(back.normaliser, m.normaliser);
    assert_eq!(back.info, m.info);
    assert_eq!(back.field.config(), m.field.config());
    let b = 3;
    let x = Mat::<f32>::from_fn(b, m.layout.width(), |i, k| {
        ((i * 31 + k * 7) % 13) as f32 / 6.0 - 1.0
    });
    let s = [0.1f32, 0.5, 0.9];
    let t: Vec<Task> = (0..b)
        .map(|i| Task::with_class(vec![0.1 * i as f32, -0.2], vec![0.3, 0.4], Some(i)).unwrap())
        .collect();
    for (a, c) in [
        (&m.field, &back.field),
        (m.score.as_ref().unwrap(), back.score.as_ref().unwrap()),
    ] {
        let (mut fa, mut fc) = (FastNet::new(a), FastNet::new(c));
        let mut oa = Mat::<f32>::zeros(b, m.layout.width());
        let mut oc = Mat::<f32>::zeros(b, m.layout.width());
        fa.forward(x.as_ref(), &s, &t, oa.as_mut()).unwrap();
        fc.forward(x.as_ref(), &s, &t, oc.as_mut()).unwrap();
        assert!(oa == oc, "outputs after reload differ");
    }
    // No temporary file of this save left behind. (Only this file's: the other tests of this
    // binary save into the same folder at the same time, and their temporaries exist briefly.)
    let leftovers: Vec<_> = std::fs::read_dir(p.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.starts_with(".model.safetensors") && name.ends_with(".tmp")
        })
        .collect();
    assert!(leftovers.is_empty());
}

#[test]
fn one_model_saved_twice_is_the_same_bytes_with_its_header_keys_sorted() {
    let m = sample_model();
    let (a, b) = (tmp("twice-a.safetensors"), tmp("twice-b.safetensors"));
    m.save(&a).unwrap();
    m.save(&b).unwrap();
    let bytes = std::fs::read(&a).unwrap();
    assert_eq!(bytes, std::fs::read(&b).unwrap());
    // The header as written: its length, a multiple of 8, then keys in sorted order (the
    // metadata keys among them), which a HashMap's order would break.
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    assert_eq!(n % 8, 0);
    let header = std::str::from_utf8(&bytes[8..8 + n]).unwrap();
    let meta_keys: Vec<usize> = [
        "xflowmp.arch",
        "xflowmp.bridge",
        "xflowmp.channel_scale",
        "xflowmp.format",
        "xflowmp.layout",
        "xflowmp.normaliser",
        "xflowmp.training",
    ]
    .iter()
    .map(|k| header.find(&format!("\"{k}\"")).unwrap())
    .collect();
    assert!(meta_keys.windows(2).all(|w| w[0] < w[1]), "{header}");
    assert!(header.find("\"__metadata__\"").unwrap() < header.find("\"field.").unwrap());
    // And the file still reads back as the model.
    assert_eq!(Model::load(&b).unwrap().info, m.info);
}

#[test]
fn bad_files_are_typed_errors() {
    let m = sample_model();
    let p = tmp("bad-source.safetensors");
    m.save(&p).unwrap();
    let bytes = std::fs::read(&p).unwrap();

    // missing file
    assert!(matches!(
        Model::load(&tmp("does-not-exist.safetensors")),
        Err(NetError::Io { .. })
    ));
    // truncated file
    let q = tmp("truncated.safetensors");
    std::fs::write(&q, &bytes[..bytes.len() / 2]).unwrap();
    assert!(
        matches!(Model::load(&q), Err(NetError::Format { .. })),
        "{:?}",
        Model::load(&q).err()
    );
    // garbage
    std::fs::write(&q, b"definitely not a safetensors file").unwrap();
    assert!(matches!(Model::load(&q), Err(NetError::Format { .. })));

    // rewrite with edited metadata / tensors
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    // Without its checksums, as the first shipped weights are: edits reach the other checks.
    let mut meta = header.metadata().clone().unwrap();
    assert!(meta.remove(xflowmp_nets::CHECKSUM_KEY).is_some());
    let write = |meta: &std::collections::HashMap<String, String>,
                 skip: &str,
                 reshape: Option<&str>| {
        let mut views = Vec::new();
        let mut owned = Vec::new();
        for (name, v) in st.tensors() {
            if name == skip {
                continue;
            }
            owned.push((name.clone(), v.shape().to_vec(), v.data().to_vec()));
        }
        for (name, shape, data) in &owned {
            let shape = if Some(name.as_str()) == reshape {
                vec![shape.iter().product::<usize>()]
            } else {
                shape.clone()
            };
            views.push((
                name.clone(),
                safetensors::tensor::TensorView::new(safetensors::Dtype::F32, shape, data).unwrap(),
            ));
        }
        let buf = safetensors::serialize(views, &Some(meta.clone())).unwrap();
        std::fs::write(&q, buf).unwrap();
        Model::load(&q)
    };
    // a missing tensor is named
    match write(&meta, "score.final.out.weight", None) {
        Err(NetError::Tensor { name, .. }) => assert_eq!(name, "score.final.out.weight"),
        other => panic!("expected a tensor error, got {:?}", other.err()),
    }
    // a wrongly shaped tensor is named
    match write(&meta, "", Some("field.down.0.block.0.conv1.weight")) {
        Err(NetError::Tensor { name, problem }) => {
            assert_eq!(name, "field.down.0.block.0.conv1.weight");
            assert!(problem.contains("shape"));
        }
        other => panic!("expected a tensor error, got {:?}", other.err()),
    }
    // metadata: missing, malformed, mismatched with the tensors
    let mut m2 = meta.clone();
    m2.remove("xflowmp.bridge");
    assert!(
        matches!(write(&m2, "", None), Err(NetError::Metadata { field, .. }) if field == "xflowmp.bridge")
    );
    let mut m2 = meta.clone();
    m2.insert("xflowmp.arch".into(), "{not json".into());
    assert!(
        matches!(write(&m2, "", None), Err(NetError::Metadata { field, .. }) if field == "xflowmp.arch")
    );
    let mut m2 = meta.clone();
    m2.insert("xflowmp.format".into(), "something-else/9".into());
    assert!(
        matches!(write(&m2, "", None), Err(NetError::Metadata { field, .. }) if field == "xflowmp.format")
    );
    let mut m2 = meta.clone();
    let mut arch = m.field.config().clone();
    arch.base_width = 16; // the tensors are for width 8
    m2.insert("xflowmp.arch".into(), serde_json::to_string(&arch).unwrap());
    assert!(matches!(write(&m2, "", None), Err(NetError::Tensor { .. })));
    let mut m2 = meta.clone();
    m2.insert(
        "xflowmp.layout".into(),
        serde_json::to_string(&MotionLayout::new(16, 3).unwrap()).unwrap(),
    );
    assert!(
        matches!(write(&m2, "", None), Err(NetError::Metadata { field, .. }) if field == "xflowmp.arch")
    );
    // not a checkpoint: resume names the missing training state
    assert!(
        matches!(Trainer::resume(&p), Err(NetError::Metadata { field, .. }) if field == "xflowmp.train")
    );
}

#[test]
fn score_term_only_where_the_method_has_one() {
    let layout = MotionLayout::new(8, 2).unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    for method in [Method::Fm, Method::OtCfm, Method::Si, Method::XFlowMp] {
        let bridge = Bridge::preset(method);
        let mut tr = Trainer::new(&arch, bridge, layout, None, quiet(2, 4, 1e-3)).unwrap();
        let st = tr.step(&mut dataset(layout, 3, 1.0)).unwrap();
        assert_eq!(tr.model().score.is_some(), bridge.has_score(), "{method:?}");
        if bridge.has_score() {
            // ‖σ ŝ + ε‖² ≈ E‖ε‖² = 1 per element for an untrained score net and small σ
            assert!(
                st.score_loss > 0.1,
                "{method:?}: score loss {}",
                st.score_loss
            );
        } else {
            assert_eq!(st.score_loss, 0.0, "{method:?}");
        }
        assert!((st.loss - st.field_loss - st.score_loss).abs() < 1e-12);
        assert!(st.field_loss > 0.0 && st.grad_norm > 0.0);
    }
    // a source with another layout is refused
    let other = MotionLayout::new(16, 2).unwrap();
    let mut tr = Trainer::new(
        &arch,
        Bridge::preset(Method::Fm),
        layout,
        None,
        quiet(2, 4, 1e-3),
    )
    .unwrap();
    assert!(matches!(
        tr.step(&mut dataset(other, 3, 1.0)),
        Err(NetError::Source(_))
    ));
    // a horizon shorter than the U-Net's down-sampling factor is refused up front
    let short = MotionLayout::new(4, 2).unwrap();
    let mut arch4 = UNetConfig::preset(ArchPreset::Tiny, short, 0);
    arch4.mults = vec![1, 2, 2, 2];
    assert!(matches!(
        Trainer::new(
            &arch4,
            Bridge::preset(Method::Fm),
            short,
            None,
            quiet(2, 4, 1e-3)
        ),
        Err(NetError::Horizon { len: 4, factor: 8 })
    ));
    // an odd horizon is fine: the levels have 9 and 5 samples
    let odd = MotionLayout::new(9, 2).unwrap();
    let arch9 = UNetConfig::preset(ArchPreset::Tiny, odd, 0);
    let mut tr9 = Trainer::new(
        &arch9,
        Bridge::preset(Method::Fm),
        odd,
        None,
        quiet(2, 4, 1e-3),
    )
    .unwrap();
    assert!(tr9
        .step(&mut dataset(odd, 3, 1.0))
        .unwrap()
        .loss
        .is_finite());
}

#[test]
fn reflow_pairs_are_learned_where_fresh_noise_leaves_a_floor() {
    // The same 8 motions as ends, once with fixed starts (a PairedSource: each end is a
    // function of its start, so the field can fit the pairs' straight lines) and once from
    // fresh noise (a MemorySource: the drift target x1 − x0 keeps the noise's variance).
    let layout = MotionLayout::new(16, 2).unwrap();
    let (ends, tasks) = dataset(layout, 8, 3.0)
        .batch(
            8,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(2),
        )
        .unwrap();
    let starts = MotionBatch::from_mat(
        layout,
        Mat::from_fn(8, layout.width(), |i, k| {
            (((i * 31 + k * 17) % 23) as f32 / 11.5 - 1.0) * 1.7
        }),
    )
    .unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    let last_loss = |source: &mut dyn BatchSource| {
        let mut tr = Trainer::new(
            &arch,
            Bridge::preset(Method::Fm),
            layout,
            None,
            quiet(3, 32, 1e-2),
        )
        .unwrap();
        tr.train_until(source, 600, None).unwrap();
        let log = tr.log();
        log[log.len() - 50..].iter().map(|x| x.loss).sum::<f64>() / 50.0
    };
    let mut paired = PairedSource::new(starts.clone(), ends.clone(), tasks.clone()).unwrap();
    // A student started from a trained field begins where that field is, and only before it
    // has stepped; weights of another architecture are refused.
    let mut teacher = Trainer::new(
        &arch,
        Bridge::preset(Method::Fm),
        layout,
        None,
        quiet(4, 8, 1e-2),
    )
    .unwrap();
    teacher.train_until(&mut paired, 5, None).unwrap();
    let student = Trainer::new(
        &arch,
        Bridge::preset(Method::Fm),
        layout,
        None,
        quiet(5, 8, 1e-2),
    )
    .unwrap()
    .with_field_weights(&teacher.model().field)
    .unwrap();
    assert_eq!(
        student.model().field.params(),
        teacher.model().field.params()
    );
    assert_eq!(
        student.ema_model().unwrap().field.params(),
        teacher.model().field.params()
    );
    assert!(
        teacher.with_field_weights(&student.model().field).is_err(),
        "after training"
    );
    let other = UNetConfig::preset(ArchPreset::Default, layout, 0);
    assert_ne!(other, arch);
    let wider = Trainer::new(
        &other,
        Bridge::preset(Method::Fm),
        layout,
        None,
        quiet(6, 8, 1e-2),
    )
    .unwrap();
    let fresh = Trainer::new(
        &arch,
        Bridge::preset(Method::Fm),
        layout,
        None,
        quiet(6, 8, 1e-2),
    )
    .unwrap();
    assert!(fresh.with_field_weights(&wider.model().field).is_err());
    let mut fresh = MemorySource::new(ends.clone(), tasks.clone()).unwrap();
    let (paired_loss, fresh_loss) = (last_loss(&mut paired), last_loss(&mut fresh));
    eprintln!("reflow: paired {paired_loss:.4}, fresh noise {fresh_loss:.4}");
    assert!(
        paired_loss * 4.0 < fresh_loss,
        "paired {paired_loss}, fresh {fresh_loss}"
    );

    // Every drawn pair is a stored one, with its task.
    let (x0, x1, drawn) = paired
        .paired_batch(
            16,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(7),
        )
        .unwrap();
    let x0 = x0.expect("a paired source gives the starts");
    for (i, task) in drawn.iter().enumerate() {
        assert!(
            (0..8).any(|j| starts.row_vec(j) == x0.row_vec(i)
                && ends.row_vec(j) == x1.row_vec(i)
                && tasks[j] == *task),
            "drawn pair {i} is not a stored (start, end, task)"
        );
    }
    // Mismatched inputs are typed errors.
    assert!(PairedSource::new(starts.clone(), ends.clone(), tasks[..7].to_vec()).is_err());
    let seven = MotionBatch::from_rows(
        layout,
        &(0..7).map(|i| starts.row_vec(i)).collect::<Vec<_>>(),
    )
    .unwrap();
    assert!(PairedSource::new(seven, ends, tasks).is_err());
}

/// A guide that shifts every drift element by `c` at every flow time.
struct ConstantGuide(f32);

impl DriftGuide for ConstantGuide {
    fn active_at(&self, _s: f64) -> bool {
        true
    }
    fn drift_shift(
        &self,
        _s: f64,
        _x_s: &[f32],
        v: &[f32],
        _task: &Task,
        shift: &mut [f32],
    ) -> Result<bool, NetError> {
        assert_eq!(v.len(), shift.len());
        shift.fill(self.0);
        Ok(true)
    }
}

/// The guide term `w · mean‖v − sg(v + Δv)‖²`: its value is `w c²` for a constant shift `c`,
/// a weight of 0 changes no bit of the run, and the trained drift settles where the two terms'
/// gradients cancel, `v = E[u] + w c`, so a guided field's drift is `w c` above an unguided one.
#[test]
fn the_guide_term_pulls_the_drift_by_its_shift() {
    let layout = MotionLayout::new(8, 2).unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    let bridge = Bridge::preset(Method::Fm);
    let trainer = || Trainer::new(&arch, bridge, layout, None, quiet(4, 8, 3e-3)).unwrap();

    let (c, w) = (0.5f32, 0.8);
    let mut guided = trainer().with_guide(Box::new(ConstantGuide(c)), w).unwrap();
    let st = guided.step(&mut dataset(layout, 4, 1.0)).unwrap();
    let expected = w * (c as f64).powi(2);
    assert!(
        (st.guide_loss - expected).abs() < 1e-6,
        "{} vs {expected}",
        st.guide_loss
    );
    assert!((st.loss - st.field_loss - st.score_loss - st.guide_loss).abs() < 1e-12);

    // Weight 0: the same weights as without a guide, bit for bit.
    let mut zero = trainer()
        .with_guide(Box::new(ConstantGuide(c)), 0.0)
        .unwrap();
    let mut plain = trainer();
    for _ in 0..3 {
        zero.step(&mut dataset(layout, 4, 1.0)).unwrap();
        plain.step(&mut dataset(layout, 4, 1.0)).unwrap();
    }
    assert_eq!(zero.model().field.params(), plain.model().field.params());

    // Trained on the same batches, the guided drift sits w·c above the unguided one.
    let (mut with, mut without) = (
        trainer().with_guide(Box::new(ConstantGuide(c)), w).unwrap(),
        trainer(),
    );
    let mut src_a = dataset(layout, 4, 1.0);
    let mut src_b = dataset(layout, 4, 1.0);
    with.train_until(&mut src_a, 400, None).unwrap();
    without.train_until(&mut src_b, 400, None).unwrap();
    let (x, tasks) = dataset(layout, 4, 1.0)
        .batch(
            4,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1),
        )
        .unwrap();
    let s = vec![0.5f32; 4];
    let mean_drift = |tr: &Trainer| {
        let out = tr
            .model()
            .field
            .forward_tape(x.mat().as_ref(), &s, &tasks)
            .unwrap();
        let n = (4 * layout.width()) as f64;
        (0..4)
            .flat_map(|i| (0..layout.width()).map(move |k| (i, k)))
            .map(|(i, k)| out[(i, k)] as f64)
            .sum::<f64>()
            / n
    };
    let gap = mean_drift(&with) - mean_drift(&without);
    let pull = w * c as f64;
    assert!(
        (gap - pull).abs() < 0.3 * pull,
        "mean drift gap {gap}, expected ≈ {pull}"
    );

    // A guide needs a field that outputs the drift, and a finite weight ≥ 0.
    let data_bridge = bridge
        .with_field_param(xflowmp_bridge::FieldParam::Data { gap: 0.05 })
        .unwrap();
    let data = Trainer::new(&arch, data_bridge, layout, None, quiet(4, 8, 3e-3)).unwrap();
    assert!(matches!(
        data.with_guide(Box::new(ConstantGuide(c)), w),
        Err(NetError::Config(_))
    ));
    assert!(matches!(
        trainer().with_guide(Box::new(ConstantGuide(c)), -1.0),
        Err(NetError::Config(_))
    ));
}

/// With guide states the guide term sits on those states and not on the bridge rows: its
/// value is still `w c²` for a constant shift, the states decide where the drift is pulled,
/// and states without a guide, of another layout, or none at all are refused.
#[test]
fn guide_states_carry_the_guide_term() {
    let layout = MotionLayout::new(8, 2).unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    let trainer = || {
        Trainer::new(
            &arch,
            Bridge::preset(Method::Fm),
            layout,
            None,
            quiet(5, 8, 3e-3),
        )
        .unwrap()
    };
    let (x, tasks) = dataset(layout, 4, 1.0)
        .batch(
            6,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3),
        )
        .unwrap();
    let states = || GuideStates::new(x.clone(), vec![0.7; 6], tasks.clone()).unwrap();
    let (c, w) = (0.25f32, 2.0);
    let mut tr = trainer()
        .with_guide(Box::new(ConstantGuide(c)), w)
        .unwrap()
        .with_guide_states(states(), 5)
        .unwrap();
    let st = tr.step(&mut dataset(layout, 4, 1.0)).unwrap();
    assert!((st.guide_loss - w * (c as f64).powi(2)).abs() < 1e-6);
    // The bridge rows carry only the flow-matching loss: the same as an unguided step's.
    let plain = trainer().step(&mut dataset(layout, 4, 1.0)).unwrap();
    assert_eq!(st.field_loss, plain.field_loss);

    assert!(matches!(
        trainer().with_guide_states(states(), 5),
        Err(NetError::Config(_))
    ));
    let other = MotionLayout::new(16, 2).unwrap();
    let (x16, t16) = dataset(other, 2, 1.0)
        .batch(
            2,
            &mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(3),
        )
        .unwrap();
    let wrong = GuideStates::new(x16, vec![0.5; 2], t16).unwrap();
    assert!(matches!(
        trainer()
            .with_guide(Box::new(ConstantGuide(c)), w)
            .unwrap()
            .with_guide_states(wrong, 5),
        Err(NetError::Source(_))
    ));
    // In end-point units the pull is B(s)⁻¹ Δv: for flow matching's path
    // B(s)⁻¹ = 1 − (1 − σ_min) s, so at s = 0.7 the term is (1 − 0.7 (1 − σ_min))² as large.
    let mut at_end = trainer()
        .with_guide(Box::new(ConstantGuide(c)), w)
        .unwrap()
        .with_guide_space(GuideSpace::EndPoint)
        .unwrap()
        .with_guide_states(states(), 5)
        .unwrap();
    let end = at_end.step(&mut dataset(layout, 4, 1.0)).unwrap();
    let shrink = (1.0 - 0.7 * (1.0 - 1e-4f64)).powi(2);
    assert!(
        (end.guide_loss / st.guide_loss - shrink).abs() < 1e-3 * shrink,
        "{} vs {}",
        end.guide_loss / st.guide_loss,
        shrink
    );
    assert!(matches!(
        trainer().with_guide_space(GuideSpace::EndPoint),
        Err(NetError::Config(_))
    ));
    assert!(GuideStates::new(x.clone(), vec![0.7; 5], tasks.clone()).is_err());
    assert!(GuideStates::new(x.clone(), vec![1.5; 6], tasks.clone()).is_err());
}
