//! PX4 parameter values on MAVLink: PX4 uses bytewise encoding for integers
//! (`MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE`): an int32's bytes travel in the float field of
//! PARAM_VALUE and PARAM_SET. The simulator's parameter table and the client share this one codec.

use mavlink::dialects::common::MavParamType;

/// A parameter value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ParamValue {
    /// `MAV_PARAM_TYPE_INT32`.
    Int(i32),
    /// `MAV_PARAM_TYPE_REAL32`.
    Float(f32),
}

impl ParamValue {
    /// As a float (integers converted by value).
    pub fn as_f32(self) -> f32 {
        match self {
            Self::Int(i) => i as f32,
            Self::Float(f) => f,
        }
    }

    /// As an integer (floats rounded).
    pub fn as_i32(self) -> i32 {
        match self {
            Self::Int(i) => i,
            Self::Float(f) => f.round() as i32,
        }
    }

    /// The float field and type as they go on the wire, bytewise for integers.
    pub fn encode(self) -> (f32, MavParamType) {
        match self {
            Self::Int(i) => (f32::from_bits(i as u32), MavParamType::MAV_PARAM_TYPE_INT32),
            Self::Float(f) => (f, MavParamType::MAV_PARAM_TYPE_REAL32),
        }
    }

    /// The value a wire float and type carry; `None` for types PX4 does not use.
    pub fn decode(raw: f32, kind: MavParamType) -> Option<Self> {
        match kind {
            MavParamType::MAV_PARAM_TYPE_INT32 => Some(Self::Int(raw.to_bits() as i32)),
            MavParamType::MAV_PARAM_TYPE_REAL32 => Some(Self::Float(raw)),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_travel_bytewise() {
        let (raw, kind) = ParamValue::Int(4001).encode();
        assert_eq!(raw.to_bits(), 4001);
        assert_eq!(ParamValue::decode(raw, kind), Some(ParamValue::Int(4001)));
        let (raw, kind) = ParamValue::Float(2.5).encode();
        assert_eq!(ParamValue::decode(raw, kind), Some(ParamValue::Float(2.5)));
        assert_eq!(ParamValue::decode(1.0, MavParamType::MAV_PARAM_TYPE_UINT8), None);
    }
}
