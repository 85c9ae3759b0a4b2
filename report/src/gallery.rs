//! [`Gallery`]: a fixed number of samples drawn uniformly from a stream of any length
//! (reservoir sampling), each kept as its contact sheet and its labels in words.

use std::fmt::Write as _;
use std::path::Path;

use farm_dataset::ShardSample;
use farm_schemas::label::KNOWN_FRICTION;
use farm_schemas::rng::Stream;

use crate::error::{ReportError, Result};

/// Most gallery samples: a report or a page holds a bounded number, whatever the dataset's size.
pub const MAX_GALLERY: usize = 64;

/// One kept sample.
#[derive(Debug, Clone)]
pub struct Item {
    /// Its split.
    pub split: String,
    /// Its labels in words (not escaped).
    pub caption: String,
    /// Its contact sheet (PNG).
    pub png: Vec<u8>,
}

/// A sample's labels in words: scene, target, deletion verdict and what moves, `p_safe`, and
/// the directions safe at the known friction.
pub fn caption(s: &ShardSample) -> String {
    let l = &s.label;
    let mut c = format!(
        "{} {} (scene {}), target {}: deletion {}",
        l.key.kind,
        l.key.param,
        l.scene.0,
        l.target,
        if l.agnostic.stable {
            "stable"
        } else {
            "unstable"
        }
    );
    if !l.agnostic.effect.is_empty() {
        let moved: Vec<String> = l.agnostic.effect.iter().map(u32::to_string).collect();
        let _ = write!(c, " (moves {})", moved.join(", "));
    }
    if let Some(p) = l.agnostic.p_safe {
        let _ = write!(c, ", p_safe {p:.2}");
    }
    if let Some(skill) = &l.skill {
        let safe: Vec<&str> = skill
            .directions
            .iter()
            .filter(|d| {
                d.outcomes
                    .iter()
                    .any(|o| o.friction == KNOWN_FRICTION && o.safe)
            })
            .map(|d| d.direction.as_str())
            .collect();
        let _ = write!(
            c,
            "; safe at µ {}: {}",
            KNOWN_FRICTION.as_str(),
            if safe.is_empty() {
                "none".to_string()
            } else {
                safe.join(" ")
            }
        );
    }
    c
}

/// Up to `capacity` samples, each of those offered equally likely to be kept.
pub struct Gallery {
    items: Vec<Item>,
    capacity: usize,
    seen: u64,
    rng: Stream,
}

impl Gallery {
    /// Keeps `capacity` samples (at most [`MAX_GALLERY`]), drawn by a stream keyed by `seed`.
    pub fn new(capacity: usize, seed: u64) -> Self {
        Gallery {
            items: Vec::new(),
            capacity: capacity.min(MAX_GALLERY),
            seen: 0,
            rng: Stream::from_words(&[seed, 0x7e9_0e7]),
        }
    }

    /// Offers one sample of `split`; `sheet` draws its contact sheet, called only for the
    /// samples kept.
    pub fn offer(
        &mut self,
        split: &str,
        s: &ShardSample,
        sheet: &dyn Fn(&ShardSample) -> std::io::Result<Vec<u8>>,
    ) -> Result<()> {
        match self.next_slot() {
            Some(slot) => self.put(slot, split, s, sheet),
            None => Ok(()),
        }
    }

    /// Counts one more sample offered and says where it goes (`None`: not kept), so a reader
    /// decodes only the samples kept; then [`Gallery::put`].
    pub fn next_slot(&mut self) -> Option<usize> {
        self.seen += 1;
        if self.items.len() < self.capacity {
            Some(self.items.len())
        } else if self.capacity > 0 {
            let j = self.rng.below(self.seen) as usize;
            (j < self.capacity).then_some(j)
        } else {
            None
        }
    }

    /// Keeps `s` in `slot` (from [`Gallery::next_slot`]).
    pub fn put(
        &mut self,
        slot: usize,
        split: &str,
        s: &ShardSample,
        sheet: &dyn Fn(&ShardSample) -> std::io::Result<Vec<u8>>,
    ) -> Result<()> {
        let item = Item {
            split: split.to_string(),
            caption: caption(s),
            png: sheet(s).map_err(|e| ReportError::io(Path::new("<contact sheet>"), e))?,
        };
        match slot.cmp(&self.items.len()) {
            std::cmp::Ordering::Less => self.items[slot] = item,
            std::cmp::Ordering::Equal => self.items.push(item),
            std::cmp::Ordering::Greater => {}
        }
        Ok(())
    }

    /// The kept samples.
    pub fn items(&self) -> &[Item] {
        &self.items
    }

    /// Samples offered.
    pub fn seen(&self) -> u64 {
        self.seen
    }

    /// Most samples kept.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gallery_is_bounded() {
        assert_eq!(Gallery::new(10_000, 0).capacity(), MAX_GALLERY);
    }
}
