//! Latency of the host's answers, from the sequence number each Contact echoes: the time
//! between sending a RigSample and receiving its Contact, summarised as p50/p99/max.

/// All measured latencies in µs (a session has at most a few million).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LatencyHistogram {
    samples_us: Vec<u64>,
}

impl LatencyHistogram {
    pub fn record(&mut self, us: u64) {
        self.samples_us.push(us);
    }
    pub fn count(&self) -> usize {
        self.samples_us.len()
    }
    /// The q-quantile (0..1) by nearest rank; None when empty.
    pub fn quantile(&self, q: f64) -> Option<u64> {
        if self.samples_us.is_empty() {
            return None;
        }
        let mut v = self.samples_us.clone();
        v.sort_unstable();
        let rank = ((q.clamp(0.0, 1.0) * v.len() as f64).ceil() as usize).clamp(1, v.len());
        Some(v[rank - 1])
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
    }
}
