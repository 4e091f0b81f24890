//! A typical MTi-10 output stream (PacketCounter, SampleTimeFine, Acceleration, RateOfTurn and
//! MagneticField in float32: 62 bytes per MTData2 frame), for the decoder's benchmarks.

use super::{
    DataType, FrameError, MtData2EncodeError, PacketValue, Xdi, encode_frame, encode_mtdata2, mid,
};

/// Bytes of one frame of [`typical_stream`].
pub const TYPICAL_FRAME_BYTES: usize = 62;

/// Why [`typical_stream`] could not encode a frame (a bug: its packets are fixed and small).
#[derive(Debug, thiserror::Error)]
pub enum TypicalStreamError {
    /// The MTData2 payload did not encode.
    #[error("encoding a typical MTData2 payload: {0:?}")]
    Payload(MtData2EncodeError),
    /// The frame did not encode.
    #[error("framing a typical MTData2 payload: {0:?}")]
    Frame(FrameError),
}

/// `frames` consecutive MTData2 frames at 100 Hz with slowly varying values.
pub fn typical_stream(frames: usize) -> Result<Vec<u8>, TypicalStreamError> {
    let mut out = Vec::with_capacity(frames * TYPICAL_FRAME_BYTES);
    let mut payload = Vec::with_capacity(64);
    for i in 0..frames {
        let t = i as f64 * 0.01;
        payload.clear();
        encode_mtdata2(
            &[
                (Xdi::of(DataType::PacketCounter), PacketValue::U16(i as u16)),
                (
                    Xdi::of(DataType::SampleTimeFine),
                    PacketValue::U32((i * 100) as u32),
                ),
                (
                    Xdi::of(DataType::Acceleration),
                    PacketValue::Floats(&[0.01 * t.sin(), -0.02 * t.cos(), 9.81]),
                ),
                (
                    Xdi::of(DataType::RateOfTurn),
                    PacketValue::Floats(&[0.001 * t.cos(), 0.002, -0.001 * t.sin()]),
                ),
                (
                    Xdi::of(DataType::MagneticField),
                    PacketValue::Floats(&[0.3, -0.1 * t.sin(), 0.9]),
                ),
            ],
            &mut payload,
        )
        .map_err(TypicalStreamError::Payload)?;
        encode_frame(mid::MT_DATA2, &payload, &mut out).map_err(TypicalStreamError::Frame)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::FrameDecoder;

    #[test]
    fn every_frame_has_the_stated_size_and_decodes() {
        let s = typical_stream(100).unwrap();
        assert_eq!(s.len(), 100 * TYPICAL_FRAME_BYTES);
        let mut d = FrameDecoder::new();
        d.push(&s);
        let mut n = 0;
        while let Some(f) = d.next_frame() {
            assert_eq!(f.mid, mid::MT_DATA2);
            n += 1;
        }
        assert_eq!(n, 100);
    }
}
