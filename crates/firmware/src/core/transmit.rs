//! Device to host: every message encoded into the transmit queue, with its loss accounted for when
//! the queue is full or the link is down (events wait for the link). Never builds a message's content.

use handmocap_protocol::frame::{MAX_FRAME, SliceSink};
use handmocap_protocol::{DeviceEvent, DeviceMessageRef};

use super::{EVENT_QUEUE, Firmware, MAX_EVENT_FRAME, TX_DATA_LIMIT};
use crate::hal::{Board, Discard, FrameMeta};
use crate::tx::TX_CAPACITY;

/// A queued event while the link is down.
#[derive(Clone, Copy, Debug)]
pub(super) struct HeldEvent {
    pub(super) bytes: [u8; MAX_EVENT_FRAME],
    pub(super) len: usize,
}

impl<B: Board> Firmware<B> {
    pub(super) fn event(&mut self, e: DeviceEvent) {
        self.reply(&DeviceMessageRef::Event(e));
    }

    pub(super) fn reply(&mut self, msg: &DeviceMessageRef<'_>) {
        self.enqueue(msg, None);
    }

    pub(super) fn enqueue(&mut self, msg: &DeviceMessageRef<'_>, meta: Option<FrameMeta>) {
        let mut frame = [0u8; MAX_FRAME];
        let mut sink = SliceSink::new(&mut frame);
        msg.encode(&mut sink);
        if sink.overflowed() {
            // Cannot happen with the protocol's sizes; a frame that did not fit is not sent.
            return;
        }
        let len = sink.len();
        let bytes = &frame[..len];
        if !self.link_up {
            match (meta, msg) {
                (Some(m), _) => self.board.discarded(
                    m.imu,
                    u64::from(m.acc_gyr),
                    u64::from(m.mag),
                    Discard::LinkDown,
                ),
                // An event keeps its cause for the host: it waits for the link.
                (None, DeviceMessageRef::Event(_))
                    if self.held_len < EVENT_QUEUE && len <= MAX_EVENT_FRAME =>
                {
                    let h = &mut self.held[(self.held_first + self.held_len) % EVENT_QUEUE];
                    h.bytes[..len].copy_from_slice(bytes);
                    h.len = len;
                    self.held_len += 1;
                }
                _ => {}
            }
            return;
        }
        let limit = if meta.is_some() {
            TX_DATA_LIMIT
        } else {
            TX_CAPACITY
        };
        if self.tx.pending() + 64 + len <= limit {
            self.flush_tx_overflow();
        }
        if !self.tx.push(bytes, meta, limit) {
            self.tx_dropped += 1;
            if let Some(m) = meta {
                self.board.discarded(
                    m.imu,
                    u64::from(m.acc_gyr),
                    u64::from(m.mag),
                    Discard::TxFull,
                );
            }
        }
    }

    /// Tells the host about frames dropped for a full queue, before anything else is sent.
    pub(super) fn flush_tx_overflow(&mut self) {
        if self.tx_dropped == 0 || !self.link_up {
            return;
        }
        let mut frame = [0u8; MAX_EVENT_FRAME];
        let mut sink = SliceSink::new(&mut frame);
        DeviceMessageRef::Event(DeviceEvent::TxOverflow {
            t_dev_us: self.board.now_us(),
            frames_dropped: self.tx_dropped,
        })
        .encode(&mut sink);
        let len = sink.len();
        if self.tx.push(&frame[..len], None, TX_CAPACITY) {
            self.tx_dropped = 0;
        }
    }

    /// Moves up to `max` queued bytes to the IN endpoint.
    pub fn pump_usb(&mut self, max: usize) -> usize {
        self.tx.pump(&mut self.board, max)
    }

    /// The USB link went down or came back. Down: queued frames (and the one half sent) are gone, and
    /// a half-received command too. Up: the events kept meanwhile go first.
    pub fn set_link(&mut self, up: bool) {
        if !up && self.link_up {
            self.tx.clear(&mut self.board);
            self.parser.reset();
        }
        if up && !self.link_up {
            while self.held_len > 0 {
                let h = self.held[self.held_first];
                self.held_first = (self.held_first + 1) % EVENT_QUEUE;
                self.held_len -= 1;
                self.tx.push(&h.bytes[..h.len], None, TX_CAPACITY);
            }
        }
        self.link_up = up;
    }
}
