//! The sensors' fault switches: a sensor that is out (no readings) or frozen (its last
//! reading again, with fresh timestamps). The sensor systems obey them; the scene's faults
//! (`faults`) set them.

use bevy::prelude::*;

/// How a sensor is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Reflect)]
pub enum SensorHealth {
    /// It measures.
    #[default]
    Working,
    /// It gives nothing.
    Blackout,
    /// It repeats its last reading, with fresh timestamps.
    Frozen,
}

/// Which sensor a fault takes out, as the sensors obey it and as a scene file writes it
/// (`sensor: Gps`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Reflect, serde::Serialize, serde::Deserialize)]
#[serde(rename = "Sensor")]
pub enum FaultSensor {
    /// The overhead tracker's view of the entity.
    Vision,
    /// The robot's GPS receiver.
    Gps,
    /// The robot's compass.
    Compass,
    /// The robot's sonar ring.
    Sonar,
}

/// The health of an entity's sensors; absent means all working. The sensor systems read
/// it: a robot's GPS, compass and sonar, and the tracker's view of a robot or obstacle.
#[derive(Component, Debug, Clone, Copy, PartialEq, Eq, Default, Reflect)]
#[reflect(Component)]
pub struct SensorFaults {
    /// The tracker's view of this entity.
    pub vision: SensorHealth,
    /// Its GPS receiver.
    pub gps: SensorHealth,
    /// Its compass.
    pub compass: SensorHealth,
    /// Its sonar ring.
    pub sonar: SensorHealth,
}

impl SensorFaults {
    /// The health of `sensor`.
    pub fn of(&self, sensor: FaultSensor) -> SensorHealth {
        match sensor {
            FaultSensor::Vision => self.vision,
            FaultSensor::Gps => self.gps,
            FaultSensor::Compass => self.compass,
            FaultSensor::Sonar => self.sonar,
        }
    }

    /// Sets `sensor`'s health to `health`; a blackout outranks a frozen sensor when two
    /// faults overlap.
    pub fn set(&mut self, sensor: FaultSensor, health: SensorHealth) {
        let slot = match sensor {
            FaultSensor::Vision => &mut self.vision,
            FaultSensor::Gps => &mut self.gps,
            FaultSensor::Compass => &mut self.compass,
            FaultSensor::Sonar => &mut self.sonar,
        };
        // A blackout outranks a frozen sensor when two faults overlap.
        if health == SensorHealth::Blackout || *slot == SensorHealth::Working {
            *slot = health;
        }
    }
}

/// The health of `sensor` on an entity with `faults`.
pub fn sensor_health(faults: Option<&SensorFaults>, sensor: FaultSensor) -> SensorHealth {
    faults.map_or(SensorHealth::Working, |f| f.of(sensor))
}
