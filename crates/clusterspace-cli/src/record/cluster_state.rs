//! `/cluster/<name>`: a cluster's variables (true, measured, desired), commands, errors
//! and status as JSON, serialised without building a JSON value.

use clusterspace::control::ControlStatus;
use clusterspace::math::ClusterVector;

/// A cluster's state at a sample: what its `/cluster/<name>` message says.
pub(super) struct ClusterState {
    pub(super) avoidance: ClusterVector,
    pub(super) command: ClusterVector,
    pub(super) command_scale: f64,
    pub(super) desired: ClusterVector,
    pub(super) escapes: u64,
    pub(super) escaping: bool,
    pub(super) measured: Option<ClusterVector>,
    pub(super) proportional: ClusterVector,
    pub(super) safety_interventions: u64,
    pub(super) shape_error_m: f64,
    pub(super) status: ControlStatus,
    pub(super) theta_c_error_deg: f64,
    pub(super) time_s: f64,
    pub(super) truth: ClusterVector,
}

impl ClusterState {
    /// The `/cluster/<name>` message, its cluster vectors by the names in `variables`.
    pub(super) fn to_json(&self, variables: &[(String, usize)]) -> Vec<u8> {
        serde_json::to_vec(&ClusterStateMessage {
            state: self,
            variables,
        })
        .expect("a cluster's state writes as JSON")
    }
}

/// A `/cluster/<name>` message, serialised without building a JSON value; its keys in name
/// order, as a JSON object's are.
struct ClusterStateMessage<'a> {
    state: &'a ClusterState,
    variables: &'a [(String, usize)],
}

impl serde::Serialize for ClusterStateMessage<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let s = self.state;
        let named = |values| Named {
            variables: self.variables,
            values,
        };
        let mut map = serializer.serialize_map(Some(14))?;
        map.serialize_entry("avoidance", &named(&s.avoidance))?;
        map.serialize_entry("command", &named(&s.command))?;
        map.serialize_entry("command_scale", &s.command_scale)?;
        map.serialize_entry("desired", &named(&s.desired))?;
        map.serialize_entry("escapes", &s.escapes)?;
        map.serialize_entry("escaping", &s.escaping)?;
        map.serialize_entry("measured", &s.measured.as_ref().map(named))?;
        map.serialize_entry("proportional", &named(&s.proportional))?;
        map.serialize_entry("safety_interventions", &s.safety_interventions)?;
        map.serialize_entry("shape_error_m", &s.shape_error_m)?;
        map.serialize_entry("status", &s.status)?;
        map.serialize_entry("theta_c_error_deg", &s.theta_c_error_deg)?;
        map.serialize_entry("time_s", &s.time_s)?;
        map.serialize_entry("true", &named(&s.truth))?;
        map.end()
    }
}

/// A cluster vector as a JSON object by variable name, in name order.
struct Named<'a> {
    variables: &'a [(String, usize)],
    values: &'a ClusterVector,
}

impl serde::Serialize for Named<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeMap;
        let mut map = serializer.serialize_map(None)?;
        for (name, k) in self.variables {
            if let Some(value) = self.values.0.get(*k) {
                map.serialize_entry(name, value)?;
            }
        }
        map.end()
    }
}

/// The JSON schema of a `/cluster/<name>` message: objects of numbers by variable name.
pub(super) const CLUSTER_STATE_SCHEMA: &str = r#"{
  "type": "object",
  "properties": {
    "time_s": {"type": "number"},
    "status": {"type": "string"},
    "true": {"type": "object", "additionalProperties": {"type": "number"}},
    "measured": {"type": ["object", "null"], "additionalProperties": {"type": "number"}},
    "desired": {"type": "object", "additionalProperties": {"type": "number"}},
    "command": {"type": "object", "additionalProperties": {"type": "number"}},
    "proportional": {"type": "object", "additionalProperties": {"type": "number"}},
    "avoidance": {"type": "object", "additionalProperties": {"type": "number"}},
    "theta_c_error_deg": {"type": "number"},
    "shape_error_m": {"type": "number"},
    "command_scale": {"type": "number"},
    "escaping": {"type": "boolean"},
    "escapes": {"type": "integer"},
    "safety_interventions": {"type": "integer"}
  }
}"#;
