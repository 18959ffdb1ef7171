//! The multi-hand tracker: one [`Estimator`] per detected hand, association
//! by handedness and Mahalanobis distance, and the rule for which hand the
//! robot follows.

use sinew_core::estimator::{Estimator, TargetMeasurement, UpdateOutcome};

/// A measured hand, as the tracker sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandMeasurement {
    /// The target measurement.
    pub measurement: TargetMeasurement,
    /// `true` for a right hand (MediaPipe's handedness label).
    pub right: bool,
    /// Detection confidence in [0, 1].
    pub score: f64,
}

/// One tracked hand.
#[derive(Debug, Clone)]
pub struct Track<E> {
    /// Track number (unique over the tracker's life).
    pub id: u32,
    /// Handedness.
    pub right: bool,
    /// Its filter.
    pub filter: E,
    /// Accepted measurements so far.
    pub accepted: u32,
    /// Rejected measurements so far.
    pub rejected: u32,
    /// Time of the last measurement associated with it [s].
    pub last_seen: f64,
    /// Running mean detection score.
    pub mean_score: f64,
}

/// Several hands at once, one estimator (a clone of a prototype) each.
///
/// Association: each detected hand goes to the live track of the same
/// handedness with the smallest Mahalanobis distance (each track takes at
/// most one hand per frame); a hand with no such track starts one. Tracks not
/// seen for `reinit_after` are dropped.
///
/// **The followed hand** (the planner's target) is the live track with the
/// most accepted measurements; ties go to the higher mean detection score.
/// So a hand that has been followed keeps being followed while it is seen,
/// and a briefly appearing second hand does not steal the target.
#[derive(Debug, Clone)]
pub struct Tracker<E: Estimator + Clone> {
    prototype: E,
    /// A track not seen for longer than this is dropped [s].
    reinit_after: f64,
    /// Live tracks.
    pub tracks: Vec<Track<E>>,
    next_id: u32,
    max_tracks: usize,
}

impl<E: Estimator + Clone> Tracker<E> {
    /// A tracker for at most `max_tracks` hands; each new track starts from a
    /// reset clone of `prototype`; a track not seen for `reinit_after` seconds
    /// is dropped.
    pub fn new(prototype: E, reinit_after: f64, max_tracks: usize) -> Self {
        let mut prototype = prototype;
        prototype.reset();
        Tracker {
            prototype,
            reinit_after,
            tracks: Vec::with_capacity(max_tracks),
            next_id: 0,
            max_tracks: max_tracks.max(1),
        }
    }

    /// Process one frame at time `t` with its detected hands. Writes, per
    /// hand and in order, the track id it went to (`u32::MAX`: none, all
    /// tracks taken) and the update outcome.
    pub fn frame(
        &mut self,
        t: f64,
        hands: &[HandMeasurement],
        out: &mut Vec<(u32, UpdateOutcome)>,
    ) {
        out.clear();
        let reinit = self.reinit_after;
        self.tracks.retain(|tr| t - tr.last_seen <= reinit);
        let mut taken = [false; 16];
        for h in hands {
            let best = self
                .tracks
                .iter()
                .enumerate()
                .filter(|(i, tr)| tr.right == h.right && !taken.get(*i).copied().unwrap_or(true))
                .filter_map(|(i, tr)| tr.filter.position_distance(&h.measurement).map(|d| (i, d)))
                .min_by(|a, b| a.1.total_cmp(&b.1));
            let index = match best {
                Some((i, _)) => i,
                None if self.tracks.len() < self.max_tracks.min(16) => {
                    self.tracks.push(Track {
                        id: self.next_id,
                        right: h.right,
                        filter: self.prototype.clone(),
                        accepted: 0,
                        rejected: 0,
                        last_seen: t,
                        mean_score: h.score,
                    });
                    self.next_id += 1;
                    self.tracks.len() - 1
                }
                None => {
                    out.push((u32::MAX, UpdateOutcome::Ignored));
                    continue;
                }
            };
            taken[index] = true;
            let tr = &mut self.tracks[index];
            let outcome = tr.filter.update(&h.measurement);
            match outcome {
                UpdateOutcome::Accepted { .. } | UpdateOutcome::Initialized => {
                    tr.accepted += 1;
                    tr.last_seen = t;
                    tr.mean_score += (h.score - tr.mean_score) / tr.accepted as f64;
                }
                UpdateOutcome::Rejected { .. } => tr.rejected += 1,
                UpdateOutcome::Ignored => {}
            }
            out.push((tr.id, outcome));
        }
        for tr in &mut self.tracks {
            tr.filter.predict(t);
        }
    }

    /// The followed track (see the type's documentation).
    pub fn followed(&self) -> Option<&Track<E>> {
        self.tracks.iter().max_by(|a, b| {
            a.accepted
                .cmp(&b.accepted)
                .then(a.mean_score.total_cmp(&b.mean_score))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Vector3};
    use sinew_core::estimator::{EkfSettings, PoseEkf};

    #[test]
    fn tracker_follows_the_established_hand() {
        let mut tr = Tracker::new(
            PoseEkf::new(EkfSettings::default()),
            EkfSettings::default().reinit_after,
            4,
        );
        let cov = Matrix3::identity() * 1e-6;
        let hand = |t: f64, p: Vector3<f64>, right: bool| HandMeasurement {
            measurement: TargetMeasurement {
                t,
                position: p,
                position_cov: cov,
                orientation: None,
            },
            right,
            score: 0.9,
        };
        let mut out = Vec::new();
        let (a, b) = (Vector3::new(0.3, 0.0, 0.4), Vector3::new(0.1, 0.2, 0.4));
        for k in 0..30 {
            let t = k as f64 / 30.0;
            let mut hands = vec![hand(t, a + Vector3::new(0.0, 0.01 * t, 0.0), true)];
            // A left hand appears for a few frames, and a second right hand
            // far away for one frame.
            if (10..15).contains(&k) {
                hands.push(hand(t, b, false));
            }
            if k == 20 {
                hands.push(hand(t, b, true));
            }
            tr.frame(t, &hands, &mut out);
            assert_eq!(out.len(), hands.len());
            let followed = tr.followed().unwrap();
            assert!(followed.right);
            assert!(
                (followed.filter.state().unwrap().position - a).norm() < 0.02,
                "frame {k}: followed the wrong hand"
            );
        }
        assert!(
            tr.tracks.iter().any(|t| !t.right),
            "the left hand got its own track"
        );
        // A hand lost for longer than reinit_after is dropped.
        tr.frame(5.0, &[], &mut out);
        assert!(tr.tracks.is_empty());
    }
}
