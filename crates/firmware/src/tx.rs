//! The transmit queue: whole frames in a 16 KiB byte ring, each with what it carries, so every
//! sample that does not reach the host is accounted for ([`Probe`]).

use crate::hal::{Discard, FrameMeta, Probe, UsbBulk};

/// Bytes the queue holds.
pub const TX_CAPACITY: usize = 16 * 1024;
/// Frames the queue holds at most (the shortest frame is 13 bytes).
const MAX_FRAMES: usize = 1024;

#[derive(Clone, Copy, Debug)]
struct Entry {
    len: u16,
    sent: u16,
    meta: Option<FrameMeta>,
}

const NO_ENTRY: Entry = Entry {
    len: 0,
    sent: 0,
    meta: None,
};

/// A queue of encoded frames waiting for the USB IN endpoint.
#[derive(Debug)]
pub struct TxQueue {
    bytes: [u8; TX_CAPACITY],
    /// Ring position of the first unsent byte of the front frame.
    head: usize,
    /// Ring position after the last byte held.
    tail: usize,
    /// Bytes held (of whole frames, the front one partly sent included).
    len: usize,
    frames: [Entry; MAX_FRAMES],
    first: usize,
    count: usize,
}

impl Default for TxQueue {
    fn default() -> Self {
        TxQueue {
            bytes: [0; TX_CAPACITY],
            head: 0,
            tail: 0,
            len: 0,
            frames: [NO_ENTRY; MAX_FRAMES],
            first: 0,
            count: 0,
        }
    }
}

impl TxQueue {
    /// Empty again (the bytes are left as they are).
    pub fn reset(&mut self) {
        self.head = 0;
        self.tail = 0;
        self.len = 0;
        self.first = 0;
        self.count = 0;
    }

    /// Bytes waiting (counting the front frame whole, as the limits do).
    pub fn pending(&self) -> usize {
        self.len
    }

    /// Appends a frame if the queue stays within `limit` bytes; `false` (and nothing written) if not.
    pub fn push(&mut self, frame: &[u8], meta: Option<FrameMeta>, limit: usize) -> bool {
        if self.len + frame.len() > limit.min(TX_CAPACITY) || self.count == MAX_FRAMES {
            return false;
        }
        // The frame goes after the last byte held, wrapping at the ring's end.
        let at = self.tail;
        let first = frame.len().min(TX_CAPACITY - at);
        self.bytes[at..at + first].copy_from_slice(&frame[..first]);
        self.bytes[..frame.len() - first].copy_from_slice(&frame[first..]);
        self.tail = (at + frame.len()) % TX_CAPACITY;
        let slot = (self.first + self.count) % MAX_FRAMES;
        self.frames[slot] = Entry {
            len: frame.len() as u16,
            sent: 0,
            meta,
        };
        self.count += 1;
        self.len += frame.len();
        true
    }

    /// Offers up to `max` bytes to the endpoint, front frame first; tells the probe of every frame
    /// whose last byte went. Returns the bytes taken.
    pub fn pump<U: UsbBulk + Probe + ?Sized>(&mut self, usb: &mut U, max: usize) -> usize {
        let mut moved = 0;
        while moved < max && self.count > 0 {
            let e = self.frames[self.first];
            let rest = usize::from(e.len - e.sent);
            // The ring's head is the front frame's first unsent byte.
            let contiguous = rest.min(TX_CAPACITY - self.head).min(max - moved);
            let taken = usb.send(&self.bytes[self.head..self.head + contiguous]);
            moved += taken;
            self.head = (self.head + taken) % TX_CAPACITY;
            let entry = &mut self.frames[self.first];
            entry.sent += taken as u16;
            if entry.sent == entry.len {
                self.len -= usize::from(entry.len);
                let meta = entry.meta;
                self.first = (self.first + 1) % MAX_FRAMES;
                self.count -= 1;
                usb.frame_sent(meta);
            } else if taken < contiguous {
                break;
            }
        }
        moved
    }

    /// Throws every queued frame away (the link went down), the half-sent one included.
    pub fn clear<P: Probe + ?Sized>(&mut self, probe: &mut P) {
        while self.count > 0 {
            let e = self.frames[self.first];
            if let Some(m) = e.meta {
                probe.discarded(
                    m.imu,
                    u64::from(m.acc_gyr),
                    u64::from(m.mag),
                    Discard::LinkDown,
                );
            }
            self.first = (self.first + 1) % MAX_FRAMES;
            self.count -= 1;
        }
        self.head = 0;
        self.tail = 0;
        self.len = 0;
        self.first = 0;
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::vec::Vec;

    use super::*;
    use handmocap_protocol::ImuId;

    #[derive(Default)]
    struct Endpoint {
        got: Vec<u8>,
        room: usize,
        sent: Vec<Option<FrameMeta>>,
        lost: u64,
    }

    impl UsbBulk for Endpoint {
        fn send(&mut self, bytes: &[u8]) -> usize {
            let n = bytes.len().min(self.room);
            self.got.extend_from_slice(&bytes[..n]);
            self.room -= n;
            n
        }
        fn receive(&mut self, _: &mut [u8]) -> usize {
            0
        }
    }

    impl Probe for Endpoint {
        fn frame_sent(&mut self, meta: Option<FrameMeta>) {
            self.sent.push(meta);
        }
        fn discarded(&mut self, _: ImuId, acc: u64, _: u64, why: Discard) {
            assert_eq!(why, Discard::LinkDown);
            self.lost += acc;
        }
    }

    #[test]
    fn frames_leave_in_order_across_the_ring_s_end_and_each_is_reported_once() {
        let mut q = TxQueue::default();
        let mut ep = Endpoint::default();
        let meta = FrameMeta {
            imu: ImuId::BASE,
            acc_gyr: 10,
            mag: 1,
        };
        let mut expected = Vec::new();
        for round in 0..40u8 {
            let frame: Vec<u8> = (0..1000).map(|i| (i as u8).wrapping_add(round)).collect();
            assert!(q.push(&frame, Some(meta), TX_CAPACITY));
            expected.extend_from_slice(&frame);
            ep.room = 700;
            q.pump(&mut ep, usize::MAX);
        }
        ep.room = usize::MAX;
        q.pump(&mut ep, usize::MAX);
        assert_eq!(ep.got, expected);
        assert_eq!(ep.sent.len(), 40);
        assert_eq!(q.pending(), 0);
    }

    #[test]
    fn a_full_queue_refuses_and_a_cleared_one_accounts_for_its_samples() {
        let mut q = TxQueue::default();
        let mut ep = Endpoint::default();
        let meta = FrameMeta {
            imu: ImuId::BASE,
            acc_gyr: 7,
            mag: 0,
        };
        let frame = [0u8; 1000];
        let mut n = 0;
        while q.push(&frame, Some(meta), 12 * 1024) {
            n += 1;
        }
        assert_eq!(n, 12);
        ep.room = 300;
        q.pump(&mut ep, usize::MAX);
        q.clear(&mut ep);
        assert_eq!(ep.lost, 12 * 7, "the half-sent frame is lost too");
        assert_eq!(q.pending(), 0);
    }
}
