//! The one record type: named, unit-suffixed channels sampled at times, row-major.
//!
//! Integrator runs (simulations, offline recoveries, co-simulations) and acceleration files read
//! from disk hold their samples in a [`Record`], so every consumer finds a channel by its name
//! (`body_acc_mps2`, `road_m`) and a producer that adds a channel shifts nothing.

/// A channel a record does not have.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no channel '{name}' in the record (it has: {channels})")]
pub struct NoChannel {
    /// The name asked for.
    pub name: String,
    /// The channels the record has, comma-separated.
    pub channels: String,
}

/// Samples of named channels: `time_s.len()` records of `channels.len()` values each.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Record {
    /// Time of each sample, s.
    pub time_s: Vec<f64>,
    /// The name of each value of a sample, unit-suffixed.
    pub channels: Vec<String>,
    /// The values, row-major (`time_s.len()` x `channels.len()`).
    pub values: Vec<f64>,
}

impl Record {
    /// An empty record of `channels`, with room for `samples`.
    pub fn with_capacity(channels: Vec<String>, samples: usize) -> Self {
        let width = channels.len();
        Record { time_s: Vec::with_capacity(samples), channels, values: Vec::with_capacity(samples * width) }
    }

    /// Appends the sample at `time_s` (`values.len()` must be the width).
    pub fn push(&mut self, time_s: f64, values: &[f64]) {
        debug_assert_eq!(values.len(), self.width());
        self.time_s.push(time_s);
        self.values.extend_from_slice(values);
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.time_s.len()
    }

    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.time_s.is_empty()
    }

    /// Values per sample.
    pub fn width(&self) -> usize {
        self.channels.len()
    }

    /// Column `k` of the records.
    pub fn column(&self, k: usize) -> Vec<f64> {
        self.values.iter().skip(k).step_by(self.width().max(1)).copied().collect()
    }

    /// Where channel `name` sits in a sample, `None` when the record has no such channel.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c == name)
    }

    /// The channel named `name`, `None` when the record has no such channel.
    pub fn channel(&self, name: &str) -> Option<Vec<f64>> {
        self.index(name).map(|k| self.column(k))
    }

    /// The samples, one slice each.
    pub fn rows(&self) -> std::slice::Chunks<'_, f64> {
        self.values.chunks(self.width().max(1))
    }

    /// Where channel `name` sits in a sample, or the error naming the channels there are.
    ///
    /// # Errors
    /// [`NoChannel`].
    pub fn require_index(&self, name: &str) -> Result<usize, NoChannel> {
        self.index(name).ok_or_else(|| NoChannel { name: name.to_string(), channels: self.channels.join(", ") })
    }

    /// The channel named `name`, or the error naming the channels there are.
    ///
    /// # Errors
    /// [`NoChannel`].
    pub fn require(&self, name: &str) -> Result<Vec<f64>, NoChannel> {
        Ok(self.column(self.require_index(name)?))
    }

    /// The named channels, interleaved sample by sample (row-major, `names.len()` per sample).
    ///
    /// # Errors
    /// [`NoChannel`] for a name the record does not have.
    pub fn interleaved(&self, names: &[String]) -> Result<Vec<f64>, NoChannel> {
        let at: Vec<usize> = names.iter().map(|n| self.require_index(n)).collect::<Result<_, _>>()?;
        Ok(self.rows().flat_map(|row| at.iter().map(move |&k| row[k])).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_are_found_by_name_whatever_their_order() {
        let mut r = Record::with_capacity(vec!["road_m".into(), "body_acc_mps2".into(), "wheel_acc_mps2".into()], 2);
        r.push(0.0, &[1.0, 2.0, 3.0]);
        r.push(0.5, &[4.0, 5.0, 6.0]);
        assert_eq!((r.len(), r.width()), (2, 3));
        assert_eq!(r.require("body_acc_mps2").unwrap(), vec![2.0, 5.0]);
        assert_eq!(r.interleaved(&["wheel_acc_mps2".into(), "road_m".into()]).unwrap(), vec![3.0, 1.0, 6.0, 4.0]);
        let missing = r.require("speed_mps").unwrap_err();
        assert_eq!(missing.channels, "road_m, body_acc_mps2, wheel_acc_mps2");
        assert!(r.channel("speed_mps").is_none());
    }
}
