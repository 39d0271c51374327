//! Weights files: recorded checksums (a flipped bit, swapped tensors and edited metadata are
//! typed errors), files without checksums still load, and every recorded record is validated
//! at load.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use xflowmp_bridge::{Bridge, Method};
use xflowmp_motion::{ChannelScale, MotionLayout, Normaliser};
use xflowmp_nets::prelude::*;
use xflowmp_nets::CHECKSUM_KEY;

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("xflowmp-nets-integrity-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn sample_model() -> Model {
    let layout = MotionLayout::new(16, 2).unwrap();
    let arch = UNetConfig::preset(ArchPreset::Tiny, layout, 0);
    Model {
        field: Network::new(&arch, 1).unwrap(),
        score: Some(Network::new(&arch, 2).unwrap()),
        bridge: Bridge::preset(Method::XFlowMp),
        layout,
        space: xflowmp_motion::MotionSpace::Grid,
        normaliser: Some(Normaliser::from_bounds(&[-1.0, -2.0], &[1.0, 2.0], 3.0).unwrap()),
        channel_scale: ChannelScale::IDENTITY,
        info: Default::default(),
    }
}

/// The tensors (name, shape, bytes) and metadata of a file.
type Contents = (Vec<(String, Vec<usize>, Vec<u8>)>, HashMap<String, String>);

fn contents(bytes: &[u8]) -> Contents {
    let st = safetensors::SafeTensors::deserialize(bytes).unwrap();
    let (_, header) = safetensors::SafeTensors::read_metadata(bytes).unwrap();
    let mut t: Vec<_> = st
        .tensors()
        .into_iter()
        .map(|(n, v)| (n, v.shape().to_vec(), v.data().to_vec()))
        .collect();
    t.sort();
    (t, header.metadata().clone().unwrap())
}

fn write(path: &Path, (tensors, meta): &Contents) -> Result<Model, NetError> {
    let views = tensors.iter().map(|(n, s, d)| {
        (
            n.clone(),
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), d).unwrap(),
        )
    });
    std::fs::write(
        path,
        safetensors::serialize(views, &Some(meta.clone())).unwrap(),
    )
    .unwrap();
    Model::load(path)
}

#[test]
fn a_flipped_bit_or_swapped_tensors_fail_the_checksum() {
    let p = tmp("sum.safetensors");
    sample_model().save(&p).unwrap();
    let bytes = std::fs::read(&p).unwrap();
    let (tensors, meta) = contents(&bytes);
    assert!(meta.contains_key(CHECKSUM_KEY));
    assert!(write(&tmp("same.safetensors"), &(tensors.clone(), meta.clone())).is_ok());

    // One bit of the last tensor's data (a finite value stays finite: only the sum sees it).
    let mut flipped = bytes.clone();
    let n = flipped.len();
    flipped[n - 2] ^= 0x01;
    let q = tmp("flipped.safetensors");
    std::fs::write(&q, &flipped).unwrap();
    let e = Model::load(&q).unwrap_err();
    assert!(matches!(e, NetError::Checksum { .. }), "{e}");
    assert!(e.to_string().contains("tensor `"), "{e}");

    // Two tensors of one shape swapped: both load as valid floats, the sums name them.
    let mut swapped = tensors.clone();
    let (i, j) = (0..swapped.len())
        .flat_map(|i| (i + 1..swapped.len()).map(move |j| (i, j)))
        .find(|&(i, j)| swapped[i].1 == swapped[j].1 && swapped[i].2 != swapped[j].2)
        .expect("two tensors of one shape");
    let d = swapped[i].2.clone();
    swapped[i].2 = swapped[j].2.clone();
    swapped[j].2 = d;
    let e = write(&tmp("swapped.safetensors"), &(swapped, meta.clone())).unwrap_err();
    assert!(matches!(e, NetError::Checksum { .. }), "{e}");

    // Edited metadata that still parses (the horizon 16 → 32) fails the metadata sum.
    let mut m2 = meta.clone();
    m2.insert(
        "xflowmp.layout".into(),
        serde_json::to_string(&MotionLayout::new(32, 2).unwrap()).unwrap(),
    );
    let e = write(&tmp("edited.safetensors"), &(tensors, m2)).unwrap_err();
    assert!(
        matches!(&e, NetError::Checksum { what, .. } if what == "the metadata"),
        "{e}"
    );
}

#[test]
fn shipped_weights_without_checksums_still_load() {
    // LASA's former XFlowMP grid weights were written before the format had checksums.
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fixtures/legacy/lasa-xflowmp-grid-before-checksums.safetensors");
    let bytes = std::fs::read(&p).unwrap();
    let (_, meta) = contents(&bytes);
    assert!(
        !meta.contains_key(CHECKSUM_KEY),
        "the shipped file has no sums"
    );
    let m = Model::load(&p).unwrap();
    // Saved again it gains them, and loads.
    let q = tmp("resaved.safetensors");
    m.save(&q).unwrap();
    assert!(contents(&std::fs::read(&q).unwrap())
        .1
        .contains_key(CHECKSUM_KEY));
    assert_eq!(Model::load(&q).unwrap().field.params(), m.field.params());
}

#[test]
fn recorded_layout_normaliser_and_scales_are_validated_at_load() {
    let p = tmp("records.safetensors");
    sample_model().save(&p).unwrap();
    let (tensors, mut meta) = contents(&std::fs::read(&p).unwrap());
    meta.remove(CHECKSUM_KEY);
    let q = tmp("records-edited.safetensors");
    let with = |key: &str, value: &str| {
        let mut m = meta.clone();
        m.insert(key.into(), value.into());
        write(&q, &(tensors.clone(), m))
    };
    let field_of = |r: Result<Model, NetError>| match r {
        Err(NetError::Metadata { field, problem }) => format!("{field}: {problem}"),
        other => panic!("expected a metadata error, got {:?}", other.err()),
    };
    // Case 1: a horizon of 10¹² (tensors of a convolutional net do not fix L).
    let e = field_of(with("xflowmp.layout", r#"{"len":1000000000000,"dof":2}"#));
    assert!(
        e.starts_with("xflowmp.layout") && e.contains("longer than"),
        "{e}"
    );
    let e = field_of(with("xflowmp.layout", r#"{"len":0,"dof":2}"#));
    assert!(e.starts_with("xflowmp.layout"), "{e}");
    // Cases 2 and 8: centre and radius of different lengths, a negative duration, a zero radius.
    for bad in [
        r#"{"center":[0.0,0.0],"radius":[1.0],"duration":3.0}"#,
        r#"{"center":[0.0,0.0],"radius":[1.0,1.0],"duration":-5.0}"#,
        r#"{"center":[0.0,0.0],"radius":[0.0,1.0],"duration":3.0}"#,
    ] {
        let e = field_of(with("xflowmp.normaliser", bad));
        assert!(e.starts_with("xflowmp.normaliser"), "{e}");
    }
    // A normaliser of 3 coordinates for a d = 2 layout.
    let e = field_of(with(
        "xflowmp.normaliser",
        r#"{"center":[0.0,0.0,0.0],"radius":[1.0,1.0,1.0],"duration":3.0}"#,
    ));
    assert!(e.contains("3 coordinates"), "{e}");
    let e = field_of(with("xflowmp.channel_scale", r#"{"scale":[1.0,0.0,1.0]}"#));
    assert!(e.starts_with("xflowmp.channel_scale"), "{e}");
    // The untouched records load.
    assert!(write(&q, &(tensors.clone(), meta.clone())).is_ok());
}

/// The space is recorded and read back; one that cannot hold the horizon, or whose states are
/// shorter than the architecture's down-sampling, is a typed error naming `xflowmp.space`.
#[test]
fn the_space_is_recorded_and_a_space_that_does_not_fit_is_refused() {
    use xflowmp_motion::{MotionSpace, SplineSpace};
    let spline = |k, p| {
        MotionSpace::Spline(SplineSpace {
            control_points: k,
            degree: p,
        })
    };
    let path = tmp("space.safetensors");
    let mut m = sample_model();
    m.space = spline(8, 3);
    m.save(&path).unwrap();
    let back = Model::load(&path).unwrap();
    assert_eq!(back.space, spline(8, 3));
    assert_eq!(
        back.state_layout().unwrap(),
        MotionLayout::new(8, 2).unwrap()
    );
    // K above L, K below p + 1, an unsupported degree: refused at load.
    for bad in [spline(17, 3), spline(3, 3), spline(8, 2)] {
        m.space = bad;
        m.save(&path).unwrap();
        let err = Model::load(&path).unwrap_err().to_string();
        assert!(err.contains("xflowmp.space"), "{bad:?}: {err}");
    }
    // A file without the key (written before spaces existed) reads as the grid.
    m.space = MotionSpace::Grid;
    m.save(&path).unwrap();
    let (tensors, mut meta) = contents(&std::fs::read(&path).unwrap());
    meta.remove("xflowmp.space");
    meta.remove(CHECKSUM_KEY);
    assert_eq!(
        write(&path, &(tensors, meta)).unwrap().space,
        MotionSpace::Grid
    );
    std::fs::remove_file(&path).ok();
}
