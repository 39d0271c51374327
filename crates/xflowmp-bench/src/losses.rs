//! What training loss logs say over a range of steps: the field and score losses' means with
//! their standard errors, how often the gradient clip acted, and which loss the clipped steps
//! came with.

use xflowmp_eval::{pearson, Stats};

use crate::error::{bail, OptionExt, Result};
use crate::plots::LossLog;

/// One log's losses over a step range.
#[derive(Debug, Clone, PartialEq)]
pub struct LossSummary {
    /// First and last step counted.
    pub steps: (u64, u64),
    /// The field loss per step.
    pub field: Stats,
    /// The score loss per step, where a score head trained.
    pub score: Option<Stats>,
    /// The gradient norms, where the log records them.
    pub grad: Option<GradSummary>,
}

/// What the gradient norms say: the clip's share of steps and which loss came with them.
#[derive(Debug, Clone, PartialEq)]
pub struct GradSummary {
    /// The global gradient norm per step, before clipping.
    pub norm: Stats,
    /// Steps whose norm exceeded the clip.
    pub clipped: usize,
    /// The largest `field loss / its median` over the clipped steps (`None` when none was).
    pub clipped_field_ratio_max: Option<f64>,
    /// The largest `score loss / its median` over the clipped steps.
    pub clipped_score_ratio_max: Option<f64>,
    /// Pearson correlation of `ln ‖g‖` with the field loss over the steps.
    pub corr_field: Option<f64>,
    /// Pearson correlation of `ln ‖g‖` with the score loss.
    pub corr_score: Option<f64>,
}

impl LossSummary {
    /// The summary of steps `from..=to` (`to` defaults to the last), clip level `clip`.
    pub fn of(log: &LossLog, from: u64, to: Option<u64>, clip: f64) -> Result<Self> {
        let keep: Vec<usize> = (0..log.step.len())
            .filter(|&i| {
                let s = log.step[i];
                s >= from as f64 && to.is_none_or(|t| s <= t as f64)
            })
            .collect();
        let (Some(&first), Some(&last)) = (keep.first(), keep.last()) else {
            bail!(
                "no steps in {from}..={} (the log has steps {}..={})",
                to.map_or("end".into(), |t| t.to_string()),
                log.step.first().copied().unwrap_or(0.0),
                log.step.last().copied().unwrap_or(0.0)
            );
        };
        let pick = |v: &[f64]| keep.iter().map(|&i| v[i]).collect::<Vec<f64>>();
        let field_loss = pick(&log.field_loss);
        let score_loss = pick(&log.score_loss);
        let field = Stats::of(&field_loss).or_missing("every field loss is NaN")?;
        let score = if log.has_score() {
            Stats::of(&score_loss)
        } else {
            None
        };
        let grad = match &log.grad_norm {
            Some(g) => {
                let norm = pick(g);
                let ln_norm: Vec<f64> = norm.iter().map(|x| x.ln()).collect();
                let clipped: Vec<usize> = (0..norm.len()).filter(|&i| norm[i] > clip).collect();
                let ratio_max = |loss: &[f64], median: f64| {
                    clipped.iter().map(|&i| loss[i] / median).reduce(f64::max)
                };
                Some(GradSummary {
                    norm: Stats::of(&norm).or_missing("every gradient norm is NaN")?,
                    clipped: clipped.len(),
                    clipped_field_ratio_max: ratio_max(&field_loss, field.median),
                    clipped_score_ratio_max: score.and_then(|s| ratio_max(&score_loss, s.median)),
                    corr_field: pearson(&ln_norm, &field_loss),
                    corr_score: score.and_then(|_| pearson(&ln_norm, &score_loss)),
                })
            }
            None => None,
        };
        Ok(Self {
            steps: (log.step[first] as u64, log.step[last] as u64),
            field,
            score,
            grad,
        })
    }
}

/// `mean ± standard error` (`s/√n`, the sample standard deviation over the root count).
fn mean_se(s: &Stats) -> String {
    format!("{:.4} ± {:.4}", s.mean, s.std / (s.count as f64).sqrt())
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("–".into(), |x| format!("{x:.digits$}"))
}

/// The Markdown table of the summaries, one row per log.
pub fn summary_table(rows: &[(String, LossSummary)], clip: f64) -> String {
    let mut out = format!(
        "| run | steps | field loss | field median | score loss | clipped (‖g‖ > {clip}) | ‖g‖ median / max \
         | clipped: field / median, max | clipped: score / median, max | corr(ln ‖g‖, field) \
         | corr(ln ‖g‖, score) |\n|---|---|---|---|---|---|---|---|---|---|---|\n"
    );
    for (name, s) in rows {
        let score = s.score.as_ref().map_or("–".into(), mean_se);
        let grad = match &s.grad {
            Some(g) => format!(
                "{} ({:.1} %) | {:.3} / {:.2} | {} | {} | {} | {}",
                g.clipped,
                100.0 * g.clipped as f64 / g.norm.count as f64,
                g.norm.median,
                g.norm.max,
                opt(g.clipped_field_ratio_max, 1),
                opt(g.clipped_score_ratio_max, 2),
                opt(g.corr_field, 3),
                opt(g.corr_score, 3)
            ),
            None => "– | – | – | – | – | –".into(),
        };
        out.push_str(&format!(
            "| {name} | {}–{} | {} | {:.4} | {score} | {grad} |\n",
            s.steps.0,
            s.steps.1,
            mean_se(&s.field),
            s.field.median
        ));
    }
    out.push_str(
        "\nLoss: mean ± standard error over the steps. Clipped: steps whose gradient norm \
         (the field and score nets' together) exceeded the clip; on them, the largest ratio of \
         each loss to its median over the steps.\n",
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;

    const LOG: &str = "step,loss,field_loss,score_loss,grad_norm,samples_per_s\n\
        1,0,1,1,0.5,10\n\
        2,0,2,1,0.5,10\n\
        3,0,3,1,0.5,10\n\
        4,0,4,1,0.5,10\n\
        5,0,10,1,4,10\n";

    #[test]
    fn hand_computed_summary() {
        let log = LossLog::parse(LOG).unwrap();
        let s = LossSummary::of(&log, 1, None, 1.0).unwrap();
        assert_eq!(s.steps, (1, 5));
        // Field losses 1, 2, 3, 4, 10: mean 4, median 3, s² = 50/4.
        assert_abs_diff_eq!(s.field.mean, 4.0);
        assert_abs_diff_eq!(s.field.median, 3.0);
        assert_abs_diff_eq!(s.field.std, 12.5f64.sqrt(), epsilon = 1e-12);
        let g = s.grad.unwrap();
        assert_eq!(g.clipped, 1);
        assert_abs_diff_eq!(g.norm.median, 0.5);
        assert_abs_diff_eq!(
            g.clipped_field_ratio_max.unwrap(),
            10.0 / 3.0,
            epsilon = 1e-12
        );
        // ln ‖g‖ is an affine map of the indicator of step 5, whose correlation with the field
        // losses is Σ(x − 4)(I − 0.2) / √(50 · 0.8) = 6/√40.
        assert_abs_diff_eq!(g.corr_field.unwrap(), 6.0 / 40f64.sqrt(), epsilon = 1e-12);
        // A constant score loss has no correlation, and a median ratio of 1.
        assert_eq!(g.corr_score, None);
        assert_abs_diff_eq!(g.clipped_score_ratio_max.unwrap(), 1.0);
    }

    #[test]
    fn the_step_range_selects_rows_and_an_empty_one_is_an_error() {
        let log = LossLog::parse(LOG).unwrap();
        let s = LossSummary::of(&log, 2, Some(4), 1.0).unwrap();
        assert_eq!(s.steps, (2, 4));
        assert_abs_diff_eq!(s.field.mean, 3.0);
        let g = s.grad.unwrap();
        assert_eq!((g.clipped, g.clipped_field_ratio_max), (0, None));
        let err = LossSummary::of(&log, 6, None, 1.0).unwrap_err().to_string();
        assert!(err.contains("no steps in 6..=end"), "{err}");
    }

    #[test]
    fn logs_without_a_score_or_gradient_column_summarise_the_field() {
        let log = LossLog::parse("step,loss,field_loss,score_loss\n1,0,2,0\n2,0,4,0\n").unwrap();
        let s = LossSummary::of(&log, 1, None, 1.0).unwrap();
        assert_eq!((s.score, s.grad.clone()), (None, None));
        let table = summary_table(&[("run".into(), s)], 1.0);
        assert!(
            table.contains("| run | 1–2 | 3.0000 ± 1.0000 | 3.0000 | – | – |"),
            "{table}"
        );
    }
}
