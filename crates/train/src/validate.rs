//! Validation: the network on the split's test fold, scored with the field's metric
//! (Cornell rectangle accuracy for a GD-only network, mAPg for the multi-task one).

use crate::TrainError;
use crate::config::ValidationConfig;
use crate::pipeline::{SampleSet, prepare_labelled};
use mtgrasp_data::Dataset;
use mtgrasp_eval::{CornellOptions, VmrdOptions, evaluate_cornell, evaluate_vmrd};
use mtgrasp_infer::Predictor;
use mtgrasp_model::ModelConfig;
use mtgrasp_scene::{PostprocessConfig, PredictionRecord};

/// Images per forward pass during validation.
const VALIDATION_BATCH: usize = 8;

/// The metric that decides the best checkpoint: `cornell_accuracy` for a GD-only network,
/// `map_g` otherwise.
pub fn primary_metric(model: &ModelConfig) -> &'static str {
    if model.od_head().is_some() {
        "map_g"
    } else {
        "cornell_accuracy"
    }
}

/// The post-processing used for validation. For a GD-only (Cornell) network the grasp
/// score threshold is lifted: the rectangle metric scores the best grasp whatever its
/// score, and a young network's graspability sits below the usual 0.01.
pub fn validation_postprocess(model: &ModelConfig, cfg: &PostprocessConfig) -> PostprocessConfig {
    let mut cfg = cfg.clone();
    if model.od_head().is_none() {
        cfg.grasp_score_threshold = 0.0;
    }
    cfg
}

/// Predictions for every image of `set`, without augmentation, with the transform the
/// model prescribes for a labelled image (letterbox; or the Cornell crop around the
/// labelled grasps, the field's protocol), mapped back to the images' pixels.
pub fn predict_set(
    predictor: &Predictor,
    set: &SampleSet,
) -> Result<Vec<PredictionRecord>, TrainError> {
    let cfg = predictor.config().clone();
    let mut records = Vec::with_capacity(set.len());
    let indices: Vec<usize> = (0..set.len()).collect();
    for chunk in indices.chunks(VALIDATION_BATCH) {
        let mut inputs = Vec::with_capacity(chunk.len());
        let mut transforms = Vec::with_capacity(chunk.len());
        for &i in chunk {
            let l = set.labelled(i)?;
            let p = prepare_labelled(&set.samples()[i], &l, &cfg)?;
            inputs.push(p.input);
            transforms.push(p.transform);
        }
        let (scenes, _, _) = predictor.run_prepared(&inputs, &transforms)?;
        for (&i, scene) in chunk.iter().zip(scenes) {
            records.push(scene.to_record(&set.samples()[i].id));
        }
    }
    Ok(records)
}

/// Scores `records` on the test ids: `(name, value)` pairs, the deciding metric first.
pub fn score(
    model: &ModelConfig,
    dataset: &Dataset,
    records: &[PredictionRecord],
    test_ids: &[String],
    validation: &ValidationConfig,
) -> Result<Vec<(String, f64)>, TrainError> {
    if model.od_head().is_none() {
        let r = evaluate_cornell(dataset, records, &CornellOptions::default(), Some(test_ids))?;
        Ok(vec![("cornell_accuracy".into(), r.accuracy)])
    } else {
        let options = VmrdOptions {
            skip_classes_without_ground_truth: validation.skip_classes_without_ground_truth,
            ..VmrdOptions::default()
        };
        let r = evaluate_vmrd(dataset, records, &options, Some(test_ids))?;
        Ok(vec![
            ("map_g".into(), r.map_g.unwrap_or(0.0)),
            ("map_od".into(), r.map_od.unwrap_or(0.0)),
            ("relation_or".into(), r.or),
            ("relation_op".into(), r.op),
            ("relation_ia".into(), r.ia),
        ])
    }
}
