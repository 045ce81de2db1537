//! endobridge-stats: latency histograms, shared by the daemon (host-side latency, TimePing
//! round trips, motion to photon) and the rig simulator (the round trip of each RigSample to
//! its Contact, from the sequence number the Contact echoes), summarised as p50/p99/max. A
//! crate of its own so that the product does not depend on its test rig.

/// Latencies in µs, in an HDR histogram: exact below 2048 µs, three significant digits
/// above, up to an hour; bounded memory (a daemon answering 4000 samples a second for weeks
/// must not grow).
#[derive(Clone, Debug)]
pub struct LatencyHistogram {
    h: hdrhistogram::Histogram<u64>,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            h: hdrhistogram::Histogram::new_with_bounds(1, 3_600_000_000, 3)
                .expect("valid histogram bounds"),
        }
    }
}

impl PartialEq for LatencyHistogram {
    fn eq(&self, other: &Self) -> bool {
        self.h == other.h
    }
}

impl LatencyHistogram {
    pub fn record(&mut self, us: u64) {
        self.h.saturating_record(us.max(1));
    }
    pub fn count(&self) -> usize {
        self.h.len() as usize
    }
    /// The q-quantile (0..1) by nearest rank; None when empty.
    pub fn quantile(&self, q: f64) -> Option<u64> {
        if self.h.is_empty() {
            return None;
        }
        let v = if q <= 0.0 {
            self.h.min()
        } else if q >= 1.0 {
            self.h.max()
        } else {
            self.h.value_at_quantile(q)
        };
        Some(self.h.highest_equivalent(v))
    }
    /// Add another histogram's counts.
    pub fn merge(&mut self, other: &Self) {
        let _ = self.h.add(&other.h);
    }
    pub fn summary(&self) -> String {
        match (self.quantile(0.5), self.quantile(0.99), self.quantile(1.0)) {
            (Some(a), Some(b), Some(c)) => format!(
                "{} answers: p50 {a} µs, p99 {b} µs, max {c} µs",
                self.count()
            ),
            _ => "no answers".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_quantiles() {
        let mut h = LatencyHistogram::default();
        assert_eq!(h.quantile(0.5), None);
        for v in 1..=100 {
            h.record(v);
        }
        assert_eq!(h.quantile(0.5), Some(50));
        assert_eq!(h.quantile(0.99), Some(99));
        assert_eq!(h.quantile(1.0), Some(100));
        assert_eq!(h.quantile(0.0), Some(1));
        assert!(h.summary().starts_with("100 answers: p50 50 µs"));
        // bounded: a million samples take no more room than a hundred
        for v in 0..1_000_000u64 {
            h.record(v % 5000);
        }
        assert_eq!(h.count(), 1_000_100);
        assert!(h.quantile(0.99).unwrap() >= 4940 && h.quantile(0.99).unwrap() <= 4960);
    }
}
