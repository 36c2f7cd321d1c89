//! Scores of one accelerator's hits against the f64 reference
//! (PROTOCOL.md, "Scores").

use crate::ray::Hit;
use crate::reference::RefHit;

/// How one ray's hit compares with its reference hit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Agreement {
    BothMiss,
    /// Same triangle, or a different one at the same distance (a tie on a
    /// shared edge), with the relative t error.
    Agree {
        t_err: f64,
    },
    /// Both hit, different triangles, t differs by more than `1e-6 · max(1, t)`.
    WrongTriangle {
        t_err: f64,
    },
    /// The accelerator hit, the reference missed.
    ExtraHit,
    /// The reference hit, the accelerator missed.
    MissedHit,
}

/// Relative t error `|t − t_ref| / max(1, t_ref)`.
pub fn t_error(t: f32, t_ref: f64) -> f64 {
    (t as f64 - t_ref).abs() / t_ref.max(1.0)
}

/// Classifies one ray. A triangle is the same when its id and its instance
/// are (in an instanced scene).
pub fn classify(hit: Option<&Hit>, reference: Option<&RefHit>) -> Agreement {
    match (hit, reference) {
        (None, None) => Agreement::BothMiss,
        (Some(_), None) => Agreement::ExtraHit,
        (None, Some(_)) => Agreement::MissedHit,
        (Some(h), Some(r)) => {
            let t_err = t_error(h.t, r.t);
            // In an instanced scene the same triangle is the same triangle
            // of the same instance; elsewhere both name no instance.
            let same = h.prim == r.prim && h.instance == r.instance;
            if same || t_err <= 1e-6 {
                Agreement::Agree { t_err }
            } else {
                Agreement::WrongTriangle { t_err }
            }
        }
    }
}

/// The error columns of a report row.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ErrorStats {
    pub rays: usize,
    pub hitmiss: usize,
    pub wrong_triangle: usize,
    pub both_hit: usize,
    pub t_err_max: f64,
    pub t_err_sum: f64,
    /// The 99.9th percentile of the relative t error over rays that both
    /// hit ([`quantile`], nearest rank): what all but one ray in a thousand
    /// stay within, which a handful of rays cannot decide as they decide the
    /// maximum.
    pub t_err_p999: f64,
}

/// The `q`-quantile of `values` by nearest rank: the smallest value that at
/// least `⌈q · n⌉` of the `n` values are at or below (0 for none). Reorders
/// `values`. `q` is clamped to `[0, 1]`; NaNs sort above every number.
pub fn quantile(values: &mut [f64], q: f64) -> f64 {
    if values.is_empty() {
        return 0.0;
    }
    let n = values.len();
    let rank = ((q.clamp(0.0, 1.0) * n as f64).ceil() as usize).clamp(1, n);
    let (_, kth, _) = values.select_nth_unstable_by(rank - 1, f64::total_cmp);
    *kth
}

impl ErrorStats {
    /// Scores a whole ray set. `hits` and `reference` are in ray order.
    pub fn compare(hits: &[Option<Hit>], reference: &[Option<RefHit>]) -> Self {
        assert_eq!(hits.len(), reference.len(), "one reference hit per ray");
        let mut s = ErrorStats {
            rays: hits.len(),
            ..Default::default()
        };
        let mut t_errs = Vec::with_capacity(hits.len());
        for (h, r) in hits.iter().zip(reference) {
            match classify(h.as_ref(), r.as_ref()) {
                Agreement::BothMiss => {}
                Agreement::ExtraHit | Agreement::MissedHit => s.hitmiss += 1,
                agreement @ (Agreement::Agree { t_err } | Agreement::WrongTriangle { t_err }) => {
                    if matches!(agreement, Agreement::WrongTriangle { .. }) {
                        s.wrong_triangle += 1;
                    }
                    s.both_hit += 1;
                    s.t_err_max = s.t_err_max.max(t_err);
                    s.t_err_sum += t_err;
                    t_errs.push(t_err);
                }
            }
        }
        s.t_err_p999 = quantile(&mut t_errs, 0.999);
        s
    }

    /// Share of rays that hit in one and miss in the other.
    pub fn hitmiss_share(&self) -> f64 {
        self.hitmiss as f64 / self.rays.max(1) as f64
    }

    /// Share of rays that hit a different triangle (beyond a tie).
    pub fn wrong_triangle_share(&self) -> f64 {
        self.wrong_triangle as f64 / self.rays.max(1) as f64
    }

    /// Mean relative t error over rays that both hit.
    pub fn t_err_mean(&self) -> f64 {
        if self.both_hit == 0 {
            0.0
        } else {
            self.t_err_sum / self.both_hit as f64
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hit(prim: u32, t: f32) -> Option<Hit> {
        Some(Hit::new(prim, t, 0.0, 0.0))
    }

    #[test]
    fn quantile_is_the_nearest_rank() {
        let mut v: Vec<f64> = (1..=1000).rev().map(f64::from).collect();
        assert_eq!(quantile(&mut v, 0.999), 999.0);
        assert_eq!(quantile(&mut v, 1.0), 1000.0);
        assert_eq!(quantile(&mut v, 0.0), 1.0);
        assert_eq!(quantile(&mut v, 0.5), 500.0);
        // 2001 values: rank ⌈0.999 · 2001⌉ = 1999.
        let mut w: Vec<f64> = (1..=2001).map(f64::from).collect();
        assert_eq!(quantile(&mut w, 0.999), 1999.0);
        assert_eq!(quantile(&mut [], 0.999), 0.0);
        assert_eq!(quantile(&mut [7.0], 0.999), 7.0);
    }

    #[test]
    fn a_few_outliers_set_the_maximum_but_not_the_999th_percentile() {
        // 2,000 rays within 1e-7 of the reference, 2 rays (0.1%) off by 0.5.
        let n = 2002;
        let reference: Vec<_> = (0..n)
            .map(|i| {
                Some(RefHit {
                    prim: i as u32,
                    instance: crate::ray::NO_INSTANCE,
                    t: 10.0,
                    b1: 0.3,
                    b2: 0.3,
                })
            })
            .collect();
        let hits: Vec<_> = (0..n)
            .map(|i| hit(i as u32, if i < 2 { 15.0 } else { 10.000001 }))
            .collect();
        let s = ErrorStats::compare(&hits, &reference);
        assert_eq!(s.both_hit, n);
        assert!((s.t_err_max - 0.5).abs() < 1e-12);
        assert!(s.t_err_p999 < 2e-7, "p99.9 {}", s.t_err_p999);
        assert!(s.t_err_mean() > 4e-4, "mean {}", s.t_err_mean());
    }
}
