//! The cursor that parses a payload: typed little-endian fields, each error naming the frame kind
//! and the field. Knows no message layout.

use super::MessageError;
use crate::imu_id::{ImuId, UnitSlot};

pub(super) struct Reader<'a> {
    kind: u8,
    bytes: &'a [u8],
    at: usize,
}

// Without `alloc` only the command side (the firmware's) parses, and some readers go unused.
#[cfg_attr(not(feature = "alloc"), allow(dead_code))]
impl<'a> Reader<'a> {
    pub(super) fn new(kind: u8, bytes: &'a [u8]) -> Self {
        Reader { kind, bytes, at: 0 }
    }

    pub(super) fn take(&mut self, n: usize, field: &'static str) -> Result<&'a [u8], MessageError> {
        match self.bytes.get(self.at..self.at + n) {
            Some(s) => {
                self.at += n;
                Ok(s)
            }
            None => Err(MessageError::Truncated {
                kind: self.kind,
                field,
                need: n,
                have: self.bytes.len(),
            }),
        }
    }

    pub(super) fn u8(&mut self, field: &'static str) -> Result<u8, MessageError> {
        Ok(self.take(1, field)?[0])
    }

    pub(super) fn u16(&mut self, field: &'static str) -> Result<u16, MessageError> {
        let b = self.take(2, field)?;
        Ok(u16::from_le_bytes([b[0], b[1]]))
    }

    pub(super) fn u32(&mut self, field: &'static str) -> Result<u32, MessageError> {
        let b = self.take(4, field)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    pub(super) fn u64(&mut self, field: &'static str) -> Result<u64, MessageError> {
        let b = self.take(8, field)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(u64::from_le_bytes(a))
    }

    pub(super) fn f32(&mut self, field: &'static str) -> Result<f32, MessageError> {
        Ok(f32::from_bits(self.u32(field)?))
    }

    pub(super) fn bool(&mut self, field: &'static str) -> Result<bool, MessageError> {
        match self.u8(field)? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(self.invalid(field, u64::from(v))),
        }
    }

    pub(super) fn invalid(&self, field: &'static str, value: u64) -> MessageError {
        MessageError::Invalid {
            kind: self.kind,
            field,
            value,
        }
    }

    pub(super) fn imu(&mut self) -> Result<ImuId, MessageError> {
        let raw = self.u8("imu")?;
        ImuId::new(raw).ok_or_else(|| self.invalid("imu", u64::from(raw)))
    }

    pub(super) fn slot(&mut self) -> Result<UnitSlot, MessageError> {
        let raw = self.u8("slot")?;
        UnitSlot::from_code(raw).ok_or_else(|| self.invalid("slot", u64::from(raw)))
    }

    /// The (ACC/GYR, MAG) index pairs of a slot's IMUs that end a plug event, if it has them.
    pub(super) fn slot_indices(
        &mut self,
        slot: UnitSlot,
    ) -> Result<Option<[(u32, u32); 3]>, MessageError> {
        if self.at == self.bytes.len() {
            return Ok(None);
        }
        let mut out = [(0, 0); 3];
        for pair in out.iter_mut().take(slot.imu_count()) {
            *pair = (self.u32("index")?, self.u32("mag_index")?);
        }
        Ok(Some(out))
    }

    pub(super) fn finish(&self) -> Result<(), MessageError> {
        let extra = self.bytes.len() - self.at;
        if extra == 0 {
            Ok(())
        } else {
            Err(MessageError::TrailingBytes {
                kind: self.kind,
                extra,
            })
        }
    }
}
