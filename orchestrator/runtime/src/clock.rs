//! A host's clock offset from the launch's, estimated NTP-style: the launch sends several
//! requests at registration; for each it notes when it sent it (`t0`, its clock) and when the
//! reply came (`t3`), the host when the request came (`t1`, the host's clock) and when it replied
//! (`t2`). Of all exchanges the one with the smallest round trip `(t3 - t0) - (t2 - t1)` is kept
//! and its offset `((t1 - t0) + (t2 - t3)) / 2` is the estimate: the host's clock minus the
//! launch's. Whatever the split of the round trip between the two directions, the true offset
//! lies within `rtt / 2` of that estimate.

use serde::Serialize;

/// One request/reply exchange, microseconds (`t0`, `t3` on the launch's clock, `t1`, `t2` on
/// the host's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exchange {
    /// The launch sent the request.
    pub t0: f64,
    /// The host received it.
    pub t1: f64,
    /// The host sent its reply.
    pub t2: f64,
    /// The launch received the reply.
    pub t3: f64,
}

impl Exchange {
    /// The time on the wire, both ways (the host's own time between receiving and replying
    /// left out).
    pub fn rtt_us(&self) -> f64 {
        (self.t3 - self.t0) - (self.t2 - self.t1)
    }

    /// The host's clock minus the launch's, assuming the two directions took equally long.
    pub fn offset_us(&self) -> f64 {
        ((self.t1 - self.t0) + (self.t2 - self.t3)) / 2.0
    }
}

/// A host's clock offset, as `summary.json` records it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ClockEstimate {
    /// The host's clock minus the launch's, microseconds (subtract it from the host's
    /// timestamps to put them on the launch's clock).
    pub offset_us: f64,
    /// The round trip of the exchange it comes from, microseconds: the true offset lies within
    /// `rtt_us / 2` of `offset_us`.
    pub rtt_us: f64,
    /// How many exchanges it was chosen from.
    pub exchanges: usize,
}

/// The estimate from the exchange with the smallest round trip; `None` when no exchange is
/// usable (none given, or every one has a non-finite time or a negative round trip).
pub fn estimate(exchanges: &[Exchange]) -> Option<ClockEstimate> {
    let usable = exchanges
        .iter()
        .filter(|e| [e.t0, e.t1, e.t2, e.t3].iter().all(|t| t.is_finite()) && e.rtt_us() >= 0.0);
    let best = usable.min_by(|a, b| a.rtt_us().total_cmp(&b.rtt_us()))?;
    Some(ClockEstimate {
        offset_us: best.offset_us(),
        rtt_us: best.rtt_us(),
        exchanges: exchanges.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An exchange with a host whose clock is `skew` ahead: the request takes `up`, the host
    /// holds it `hold`, the reply takes `down` (all µs), sent at launch time `t0`.
    fn exchange(t0: f64, skew: f64, up: f64, hold: f64, down: f64) -> Exchange {
        let t1 = t0 + up + skew;
        let t2 = t1 + hold;
        Exchange {
            t0,
            t1,
            t2,
            t3: t2 - skew + down,
        }
    }

    #[test]
    fn a_known_skew_is_found_within_half_the_round_trip_of_the_best_exchange() {
        let skew = 3_250_000.0;
        // Very asymmetric delays, one exchange much faster than the others.
        let exchanges = [
            exchange(1.0e15, skew, 12_000.0, 40.0, 200.0),
            exchange(1.0e15 + 50_000.0, skew, 150.0, 30.0, 7_000.0),
            exchange(1.0e15 + 90_000.0, skew, 310.0, 25.0, 90.0),
            exchange(1.0e15 + 120_000.0, skew, 2_000.0, 50.0, 2_500.0),
        ];
        let e = estimate(&exchanges).expect("usable exchanges");
        assert_eq!(e.exchanges, 4);
        assert!(
            (e.rtt_us - 400.0).abs() < 1e-3,
            "the best round trip: {e:?}"
        );
        assert!(
            (e.offset_us - skew).abs() <= e.rtt_us / 2.0,
            "{} is farther than rtt/2 = {} from the skew {skew}",
            e.offset_us,
            e.rtt_us / 2.0
        );
        // The asymmetry of the best exchange is what it is off by: (310 - 90) / 2.
        assert!((e.offset_us - skew - 110.0).abs() < 1e-3, "{e:?}");
        // An average of all exchanges would be far outside the bound.
        let mean = exchanges.iter().map(Exchange::offset_us).sum::<f64>() / 4.0;
        assert!((mean - skew).abs() > e.rtt_us / 2.0, "{mean}");
    }

    #[test]
    fn a_negative_skew_and_symmetric_delays_are_found_exactly() {
        let e = estimate(&[exchange(5.0e14, -1_500_000.0, 120.0, 10.0, 120.0)]).expect("one");
        assert!((e.offset_us + 1_500_000.0).abs() < 1e-3, "{e:?}");
        assert!((e.rtt_us - 240.0).abs() < 1e-3, "{e:?}");
    }

    #[test]
    fn no_usable_exchange_gives_no_estimate() {
        assert_eq!(estimate(&[]), None);
        let bad = Exchange {
            t0: 10.0,
            t1: f64::NAN,
            t2: 12.0,
            t3: 20.0,
        };
        let backwards = Exchange {
            t0: 10.0,
            t1: 11.0,
            t2: 30.0,
            t3: 20.0,
        };
        assert_eq!(estimate(&[bad, backwards]), None);
    }
}
