//! A recorded log as console frames: frame k holds everything up to the (k+1)-th telemetry
//! snapshot (the messages before the first one belong to frame 0), so stepping through frames
//! steps through the grid's time steps with each step's recommendation and events. The view at
//! a frame is the same fold as the live console's (`view::ConsoleView`) over the log's messages
//! up to that frame; snapshots every few frames keep a seek short.

use serde::Serialize;

use super::view::ConsoleView;
use crate::msgs::{GridInfo, Message};

/// At most this many snapshots are kept, whatever the log's length.
const MAX_SNAPSHOTS: usize = 64;
const MIN_SNAPSHOT_EVERY: usize = 32;

/// One frame as the slider labels it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameLabel {
    pub step: u32,
    pub scenario: String,
}

pub struct Timeline {
    messages: Vec<Message>,
    /// End (exclusive) in `messages` of each frame.
    frame_end: Vec<usize>,
    labels: Vec<FrameLabel>,
    every: usize,
    /// `snapshots[j]`: the view after frame `j * every`.
    snapshots: Vec<ConsoleView>,
}

impl Timeline {
    pub fn new(messages: Vec<Message>) -> Timeline {
        let mut frame_end = Vec::new();
        let mut labels = Vec::new();
        let mut seen_telemetry = false;
        for (k, m) in messages.iter().enumerate() {
            if let Message::Telemetry(t) = m {
                if seen_telemetry {
                    frame_end.push(k);
                }
                seen_telemetry = true;
                labels.push(FrameLabel {
                    step: t.step,
                    scenario: t.scenario.clone(),
                });
            }
        }
        frame_end.push(messages.len());
        if labels.is_empty() {
            labels.push(FrameLabel {
                step: 0,
                scenario: String::new(),
            });
        }
        let every = frame_end
            .len()
            .div_ceil(MAX_SNAPSHOTS)
            .max(MIN_SNAPSHOT_EVERY);
        let mut snapshots = Vec::new();
        let mut view = ConsoleView::new();
        let mut done = 0;
        for (k, &end) in frame_end.iter().enumerate() {
            for m in &messages[done..end] {
                view.apply(m.clone());
            }
            done = end;
            if k % every == 0 {
                snapshots.push(view.clone());
            }
        }
        Timeline {
            messages,
            frame_end,
            labels,
            every,
            snapshots,
        }
    }

    pub fn frames(&self) -> usize {
        self.frame_end.len()
    }

    pub fn labels(&self) -> &[FrameLabel] {
        &self.labels
    }

    /// The grid the log describes (its first `GridInfo`).
    pub fn info(&self) -> Option<&GridInfo> {
        self.messages.iter().find_map(|m| match m {
            Message::GridInfo(g) => Some(g),
            _ => None,
        })
    }

    /// The view after frame `frame` (the last frame when past the end).
    pub fn view_at(&self, frame: usize) -> ConsoleView {
        let frame = frame.min(self.frame_end.len() - 1);
        let j = (frame / self.every).min(self.snapshots.len() - 1);
        let mut view = self.snapshots[j].clone();
        let from = self.frame_end[j * self.every];
        for m in &self.messages[from..self.frame_end[frame]] {
            view.apply(m.clone());
        }
        view
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msgs::{GridEvent, GridTelemetry, Recommendation, event_kind};

    fn telemetry(step: u32) -> Message {
        Message::Telemetry(GridTelemetry {
            step,
            scenario: "s".into(),
            ..Default::default()
        })
    }

    #[test]
    fn frames_cut_at_each_telemetry_and_seek_matches_a_full_fold() {
        let mut msgs = vec![Message::GridInfo(GridInfo::default())];
        for step in 0..200u32 {
            msgs.push(telemetry(step));
            msgs.push(Message::Recommendation(Recommendation {
                step,
                ..Default::default()
            }));
            if step % 7 == 3 {
                msgs.push(Message::Event(GridEvent {
                    kind: event_kind::ADVERSARY_TRIP,
                    step,
                    ..Default::default()
                }));
            }
        }
        let tl = Timeline::new(msgs.clone());
        assert_eq!(tl.frames(), 200);
        for frame in [0usize, 1, 31, 32, 33, 150, 199, 500] {
            let last = frame.min(199) as u32;
            let mut full = ConsoleView::new();
            // Everything up to the telemetry of step last + 1.
            let end = msgs
                .iter()
                .position(|m| matches!(m, Message::Telemetry(t) if t.step == last + 1))
                .unwrap_or(msgs.len());
            for m in &msgs[..end] {
                full.apply(m.clone());
            }
            let seek = tl.view_at(frame);
            assert_eq!(seek.state(), full.state(), "frame {frame}");
            assert_eq!(seek.events(), full.events());
            assert_eq!(seek.state().step, Some(last));
        }
    }
}
