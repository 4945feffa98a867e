//! PX4 parameters the simulator honours, with PX4's bytewise encoding of integers
//! (`uav_fc::params`).

use mavlink::dialects::common::{MavMessage, MavParamType, PARAM_VALUE_DATA};
use uav_fc::params::ParamValue as Value;

/// Names and defaults (PX4's, except where the comment says why not).
const DEFAULTS: [(&str, Value); 22] = [
    ("CAL_ACC0_ID", Value::Int(1_310_988)),
    ("CAL_GYRO0_ID", Value::Int(1_310_988)),
    ("CAL_MAG0_ID", Value::Int(197_388)),
    ("COM_DISARM_LAND", Value::Float(2.0)),
    ("COM_DISARM_PRFLT", Value::Float(10.0)),
    ("COM_OBL_RC_ACT", Value::Int(0)),
    ("COM_OF_LOSS_T", Value::Float(1.0)),
    ("COM_RC_IN_MODE", Value::Int(1)),
    ("MAV_SYS_ID", Value::Int(1)),
    ("MIS_TAKEOFF_ALT", Value::Float(2.5)),
    ("MPC_ACC_HOR", Value::Float(3.0)),
    ("MPC_LAND_SPEED", Value::Float(0.7)),
    ("MPC_TKO_SPEED", Value::Float(1.5)),
    ("MPC_XY_CRUISE", Value::Float(5.0)),
    ("MPC_XY_VEL_MAX", Value::Float(12.0)),
    ("MPC_Z_VEL_MAX_DN", Value::Float(1.5)),
    ("MPC_Z_VEL_MAX_UP", Value::Float(3.0)),
    ("NAV_DLL_ACT", Value::Int(0)),
    ("NAV_RCL_ACT", Value::Int(2)),
    // PX4's default is 60 m; indoors the return altitude is clamped to the world's ceiling anyway.
    ("RTL_RETURN_ALT", Value::Float(60.0)),
    ("SYS_AUTOSTART", Value::Int(4001)),
    ("SYS_HITL", Value::Int(0)),
];

/// Why a PARAM_SET was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SetError {
    /// No such parameter.
    Unknown(String),
    /// The type does not match the parameter's.
    WrongType(String),
}

/// The parameter table, in PX4's order (sorted by name).
#[derive(Debug, Clone)]
pub struct Params {
    entries: Vec<(&'static str, Value)>,
    revision: u64,
}

impl Default for Params {
    fn default() -> Self {
        Self { entries: DEFAULTS.to_vec(), revision: 0 }
    }
}

impl Params {
    /// Defaults with `MAV_SYS_ID` set.
    pub fn with_sysid(sysid: u8) -> Self {
        let mut p = Self::default();
        p.entries.iter_mut().filter(|(n, _)| *n == "MAV_SYS_ID").for_each(|e| e.1 = Value::Int(sysid.into()));
        p
    }

    /// A value by name.
    pub fn get(&self, name: &str) -> Option<Value> {
        self.entries.iter().find(|(n, _)| *n == name).map(|(_, v)| *v)
    }

    /// Increments on every successful set: users that derive settings from the table compare it.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// A float parameter (integers converted), NaN if missing.
    pub fn f(&self, name: &str) -> f64 {
        self.get(name).map_or(f64::NAN, |v| f64::from(v.as_f32()))
    }

    /// An integer parameter.
    pub fn i(&self, name: &str) -> i32 {
        self.get(name).map_or(0, Value::as_i32)
    }

    /// Sets from a PARAM_SET's raw float and type.
    pub fn set(&mut self, name: &str, raw: f32, kind: MavParamType) -> Result<usize, SetError> {
        let index = self
            .entries
            .iter()
            .position(|(n, _)| *n == name)
            .ok_or_else(|| SetError::Unknown(name.into()))?;
        let entry = &mut self.entries[index];
        entry.1 = match (entry.1, Value::decode(raw, kind)) {
            (Value::Float(_), Some(v @ Value::Float(_))) | (Value::Int(_), Some(v @ Value::Int(_))) => v,
            _ => return Err(SetError::WrongType(name.into())),
        };
        self.revision += 1;
        Ok(index)
    }

    /// Index of a parameter by name.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.entries.iter().position(|(n, _)| *n == name)
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True if there are none.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// PARAM_VALUE for entry `index`.
    pub fn value_message(&self, index: usize) -> Option<MavMessage> {
        let (name, value) = self.entries.get(index)?;
        let (param_value, param_type) = value.encode();
        Some(MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
            param_value,
            param_count: self.entries.len() as u16,
            param_index: index as u16,
            param_id: (*name).into(),
            param_type,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_are_encoded_bytewise() {
        let p = Params::with_sysid(3);
        let MavMessage::PARAM_VALUE(v) = p.value_message(p.index_of("MAV_SYS_ID").unwrap()).unwrap() else {
            panic!("not a PARAM_VALUE")
        };
        assert_eq!(v.param_value.to_bits(), 3);
        assert_eq!(v.param_type, MavParamType::MAV_PARAM_TYPE_INT32);
        assert_eq!(v.param_id.to_str().unwrap(), "MAV_SYS_ID");
    }

    #[test]
    fn set_checks_name_and_type() {
        let mut p = Params::default();
        p.set("MIS_TAKEOFF_ALT", 1.5, MavParamType::MAV_PARAM_TYPE_REAL32).unwrap();
        assert!((p.f("MIS_TAKEOFF_ALT") - 1.5).abs() < 1e-6);
        p.set("COM_OBL_RC_ACT", f32::from_bits(4), MavParamType::MAV_PARAM_TYPE_INT32).unwrap();
        assert_eq!(p.i("COM_OBL_RC_ACT"), 4);
        assert!(matches!(p.set("NOPE", 1.0, MavParamType::MAV_PARAM_TYPE_REAL32), Err(SetError::Unknown(_))));
        assert!(matches!(
            p.set("COM_OBL_RC_ACT", 4.0, MavParamType::MAV_PARAM_TYPE_REAL32),
            Err(SetError::WrongType(_))
        ));
        let names: Vec<_> = DEFAULTS.iter().map(|d| d.0).collect();
        let mut sorted = names.clone();
        sorted.sort_unstable();
        assert_eq!(names, sorted, "PX4 lists parameters sorted by name");
    }
}
