//! Between the connections and the predictor: at most one waiting frame per stream (a newer
//! frame replaces it, so a stream's latency stays bounded however fast its client sends), and
//! the streams opened and closed since the worker last looked.

use std::collections::BTreeMap;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::Instant;

use egopat3d_online::{Frame, StreamId};

use crate::worker::Link;

/// A decoded frame waiting for the predictor.
pub struct Job {
    /// Its stream.
    pub stream: StreamId,
    /// The frame as the predictor takes it.
    pub frame: Frame,
    /// Capture time, as the client sent it.
    pub t: f64,
    /// Frame number (the client's, else the server's count).
    pub index: u64,
    /// The frame starts a new action.
    pub reset: bool,
    /// When its message arrived.
    pub received: Instant,
}

/// What the worker takes in one go.
#[derive(Default)]
pub struct Batch {
    /// Streams opened, with where their replies go.
    pub opened: Vec<(StreamId, Link)>,
    /// One frame per stream.
    pub jobs: Vec<Job>,
    /// Streams closed.
    pub closed: Vec<StreamId>,
}

#[derive(Default)]
struct Slots {
    opened: Vec<(StreamId, Link)>,
    pending: BTreeMap<StreamId, Job>,
    closed: Vec<StreamId>,
    stopped: bool,
}

/// The waiting frames (see the module docs).
#[derive(Default)]
pub struct Mailbox {
    slots: Mutex<Slots>,
    ready: Condvar,
}

impl Mailbox {
    fn lock(&self) -> MutexGuard<'_, Slots> {
        // a panic elsewhere while holding the lock leaves plain data behind: keep serving
        self.slots.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// A stream opens.
    pub fn open(&self, stream: StreamId, link: Link) {
        self.lock().opened.push((stream, link));
        self.ready.notify_one();
    }

    /// Leaves `job` for the predictor; true when it replaced its stream's waiting frame (the
    /// replaced frame's reset carries over).
    pub fn submit(&self, mut job: Job) -> bool {
        let mut slots = self.lock();
        let replaced = slots.pending.remove(&job.stream);
        if let Some(old) = &replaced {
            job.reset |= old.reset;
        }
        slots.pending.insert(job.stream, job);
        drop(slots);
        self.ready.notify_one();
        replaced.is_some()
    }

    /// A stream closes: its waiting frame is dropped.
    pub fn close(&self, stream: StreamId) {
        let mut slots = self.lock();
        slots.pending.remove(&stream);
        slots.closed.push(stream);
        drop(slots);
        self.ready.notify_one();
    }

    /// The worker stops after what it has.
    pub fn stop(&self) {
        self.lock().stopped = true;
        self.ready.notify_all();
    }

    /// Waits for something to do; None once stopped.
    pub fn take(&self) -> Option<Batch> {
        let mut slots = self.lock();
        loop {
            if slots.stopped {
                return None;
            }
            if !(slots.opened.is_empty() && slots.pending.is_empty() && slots.closed.is_empty()) {
                let slots = &mut *slots;
                return Some(Batch {
                    opened: std::mem::take(&mut slots.opened),
                    jobs: std::mem::take(&mut slots.pending).into_values().collect(),
                    closed: std::mem::take(&mut slots.closed),
                });
            }
            slots = self.ready.wait(slots).unwrap_or_else(|p| p.into_inner());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{DynamicImage, RgbImage};

    fn job(stream: u64, index: u64, reset: bool) -> Job {
        Job {
            stream: StreamId(stream),
            frame: Frame::new(DynamicImage::ImageRgb8(RgbImage::new(2, 2))),
            t: index as f64,
            index,
            reset,
            received: Instant::now(),
        }
    }

    #[test]
    fn a_newer_frame_replaces_the_waiting_one_and_keeps_its_reset() {
        let m = Mailbox::default();
        assert!(!m.submit(job(1, 0, true)));
        assert!(m.submit(job(1, 1, false)));
        assert!(!m.submit(job(2, 0, false)));
        m.close(StreamId(3));
        let b = m.take().unwrap();
        assert_eq!(b.jobs.len(), 2);
        assert_eq!((b.jobs[0].stream, b.jobs[0].index), (StreamId(1), 1));
        assert!(b.jobs[0].reset, "the replaced frame's reset is kept");
        assert_eq!(b.closed, vec![StreamId(3)]);
        // a closed stream's waiting frame goes with it
        m.submit(job(4, 0, false));
        m.close(StreamId(4));
        assert!(m.take().unwrap().jobs.is_empty());
        m.stop();
        assert!(m.take().is_none());
    }
}
