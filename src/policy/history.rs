//! The GTrXL history ring (DESIGN.md §4): a fixed-size memory of the last `slots` per-step entries
//! (`memory_out` of the model, one row of `dim` floats per layer), allocated once. Each entry is
//! written twice, at `w` and `w + slots`, so the chronological window (oldest first, newest
//! last) is always one contiguous slice: the model reads it in place, with no copy per step.

#[derive(Clone, Debug)]
pub struct HistoryRing {
    layers: usize,
    slots: usize,
    dim: usize,
    /// Per layer: 2 × slots rows of `dim`.
    buf: Vec<f32>,
    /// Row the next entry goes to, in [0, slots).
    next: usize,
    /// Entries written since the last reset (saturates at `slots`).
    len: usize,
    /// Layer-major copy for models with more than one layer.
    stacked: Vec<f32>,
}

impl HistoryRing {
    pub fn new(layers: usize, slots: usize, dim: usize) -> HistoryRing {
        HistoryRing {
            layers,
            slots,
            dim,
            buf: vec![0.0; layers * 2 * slots * dim],
            next: 0,
            len: 0,
            stacked: if layers > 1 {
                vec![0.0; layers * slots * dim]
            } else {
                Vec::new()
            },
        }
    }

    pub fn layers(&self) -> usize {
        self.layers
    }
    pub fn slots(&self) -> usize {
        self.slots
    }
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// How many of the window's last slots hold entries (the model's `memory_len`).
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Forget everything (scenario start, topology discontinuity). Old rows stay in memory but
    /// are outside `len`, which the model masks.
    pub fn reset(&mut self) {
        self.next = 0;
        self.len = 0;
    }

    /// Append this step's entries: `layers × dim` floats, layer-major.
    pub fn push(&mut self, entry: &[f32]) -> Result<(), String> {
        if entry.len() != self.layers * self.dim {
            return Err(format!(
                "memory entry has {} values, the ring needs {} layers × {}",
                entry.len(),
                self.layers,
                self.dim
            ));
        }
        let (d, m) = (self.dim, self.slots);
        for l in 0..self.layers {
            let src = &entry[l * d..(l + 1) * d];
            let base = l * 2 * m * d;
            let a = base + self.next * d;
            let b = base + (self.next + m) * d;
            self.buf[a..a + d].copy_from_slice(src);
            self.buf[b..b + d].copy_from_slice(src);
        }
        self.next = (self.next + 1) % m;
        self.len = (self.len + 1).min(m);
        Ok(())
    }

    /// The memory tensor's data, `[layers, slots, dim]`, chronological with the newest entry
    /// last. A view into the ring for one layer; a copy into a preallocated buffer otherwise.
    pub fn window(&mut self) -> &[f32] {
        let (d, m) = (self.dim, self.slots);
        // After writing row w the newest entry sits at w + m, so rows next..next + m are in order.
        let start = self.next * d;
        if self.layers == 1 {
            return &self.buf[start..start + m * d];
        }
        for l in 0..self.layers {
            let base = l * 2 * m * d;
            self.stacked[l * m * d..(l + 1) * m * d]
                .copy_from_slice(&self.buf[base + start..base + start + m * d]);
        }
        &self.stacked
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn window_is_chronological_and_newest_last() {
        let mut r = HistoryRing::new(1, 3, 2);
        assert_eq!(r.len(), 0);
        for k in 1..=5 {
            r.push(&[k as f32, -(k as f32)]).expect("push");
        }
        assert_eq!(r.len(), 3);
        assert_eq!(r.window(), &[3.0, -3.0, 4.0, -4.0, 5.0, -5.0]);
        r.reset();
        r.push(&[9.0, 9.0]).expect("push");
        assert_eq!(r.len(), 1);
        assert_eq!(&r.window()[4..], &[9.0, 9.0]);
        assert!(r.push(&[1.0]).is_err());
    }

    #[test]
    fn several_layers_are_stacked_layer_major() {
        let mut r = HistoryRing::new(2, 2, 1);
        r.push(&[1.0, 10.0]).expect("push");
        r.push(&[2.0, 20.0]).expect("push");
        r.push(&[3.0, 30.0]).expect("push");
        assert_eq!(r.window(), &[2.0, 3.0, 20.0, 30.0]);
    }
}
