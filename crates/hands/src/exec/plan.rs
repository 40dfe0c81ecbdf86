//! Activation buffers planned once at load: each computed tensor gets a slot that is reused once
//! every reader of the tensor before it has run.

use super::Step;

/// Where a tensor lives at run time.
#[derive(Debug, Clone, Copy, Default)]
pub struct Place {
    /// Buffer index.
    pub slot: usize,
    /// Elements.
    pub len: usize,
}

/// The slot plan: a place per graph tensor (constants get none) and each slot's largest size.
pub struct Plan {
    /// By graph tensor index.
    pub places: Vec<Option<Place>>,
    /// Capacity of each slot, in floats.
    pub capacities: Vec<usize>,
}

struct Slots {
    capacities: Vec<usize>,
    free: Vec<usize>,
}

impl Slots {
    /// The free slot that fits `len` best (the smallest big enough, else the largest), or a new one.
    fn take(&mut self, len: usize) -> usize {
        let caps = &self.capacities;
        let best = self
            .free
            .iter()
            .enumerate()
            .filter(|(_, s)| caps[**s] >= len)
            .min_by_key(|(_, s)| caps[**s])
            .or_else(|| self.free.iter().enumerate().max_by_key(|(_, s)| caps[**s]))
            .map(|(i, _)| i);
        let slot = match best {
            Some(i) => self.free.swap_remove(i),
            None => {
                self.capacities.push(0);
                self.capacities.len() - 1
            }
        };
        self.capacities[slot] = self.capacities[slot].max(len);
        slot
    }
}

/// Assigns slots to the graph input, every step's output and so the graph outputs; `lens` holds
/// each tensor's element count.
pub fn plan(steps: &[Step], input: usize, outputs: &[usize], lens: &[usize]) -> Plan {
    let mut last_read = vec![None; lens.len()];
    for (i, step) in steps.iter().enumerate() {
        for t in step.reads() {
            last_read[t] = Some(i);
        }
    }
    let mut slots = Slots {
        capacities: Vec::new(),
        free: Vec::new(),
    };
    let mut places = vec![None; lens.len()];
    places[input] = Some(Place {
        slot: slots.take(lens[input]),
        len: lens[input],
    });
    for (i, step) in steps.iter().enumerate() {
        let len = lens[step.output];
        places[step.output] = Some(Place {
            slot: slots.take(len),
            len,
        });
        for t in step.reads() {
            let done = last_read[t] == Some(i) && !outputs.contains(&t);
            if let (true, Some(p)) = (done, places[t]) {
                slots.free.push(p.slot);
                last_read[t] = None;
            }
        }
    }
    Plan {
        places,
        capacities: slots.capacities,
    }
}
