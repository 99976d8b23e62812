//! Which body is which, for what the simulator knows and the camera cannot label: the
//! instance mask (which body each pixel shows) and the damaging contacts (which two bodies
//! met, where, how fast). Attention maps are measured against both.

use std::collections::BTreeMap;

use ponnet_domain::CollisionType;
use serde::Serialize;

/// One body of a scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Body {
    /// Floor and walls.
    Room,
    /// The furniture the target goes on (top, legs, base).
    Destination,
    /// An obstacle: its index in [`Scene::obstacles`](crate::Scene::obstacles).
    Obstacle(usize),
    /// The held target.
    Target,
    /// The robot's forearm, palm and fingers.
    Arm,
}

/// Obstacles a mask can tell apart (codes 2 to 253).
pub const MASK_OBSTACLES: usize = 252;

impl Body {
    /// The body's value in the instance mask: 0 room (and no hit), 1 destination, 2 + k
    /// obstacle k, 254 target, 255 arm.
    pub fn mask_code(self) -> u8 {
        match self {
            Self::Room => 0,
            Self::Destination => 1,
            Self::Obstacle(k) => 2 + k.min(MASK_OBSTACLES - 1) as u8,
            Self::Target => 254,
            Self::Arm => 255,
        }
    }

    /// The collider user data of the body: its role in the low byte (the contact typing of
    /// [`crate::physics`]), the obstacle index above it.
    pub fn user_data(self) -> u128 {
        match self {
            Self::Room => 0,
            Self::Destination => 1,
            Self::Obstacle(k) => 2 | (k as u128) << 8,
            Self::Target => 3,
            Self::Arm => 4,
        }
    }

    /// The body of a collider's user data (see [`Body::user_data`]).
    pub fn from_user_data(v: u128) -> Self {
        match v & 0xff {
            1 => Self::Destination,
            2 => Self::Obstacle((v >> 8) as usize),
            3 => Self::Target,
            4 => Self::Arm,
            _ => Self::Room,
        }
    }
}

/// A contact faster than `v_dc`: a damaging collision.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DamagingContact {
    /// Its type (AO, TO, OO, OD).
    #[serde(rename = "type")]
    pub kind: CollisionType,
    /// The two bodies, in order.
    pub bodies: [Body; 2],
    /// The contact point in world coordinates (metres; y up) at the fastest moment.
    pub point: [f32; 3],
    /// The relative speed there, m/s.
    pub speed: f32,
}

/// The fastest damaging contact of each (type, pair of bodies) over a motion.
#[derive(Debug, Clone, Default)]
pub struct ContactLog {
    fastest: BTreeMap<(CollisionType, [Body; 2]), DamagingContact>,
}

impl ContactLog {
    /// Keeps `c` when it is the fastest of its type and pair so far.
    pub fn record(&mut self, mut c: DamagingContact) {
        if c.bodies[1] < c.bodies[0] {
            c.bodies.swap(0, 1);
        }
        let slot = self.fastest.entry((c.kind, c.bodies)).or_insert(c);
        if c.speed > slot.speed {
            *slot = c;
        }
    }

    /// Every kept contact, fastest first.
    pub fn contacts(&self) -> Vec<DamagingContact> {
        let mut v: Vec<DamagingContact> = self.fastest.values().copied().collect();
        v.sort_by(|a, b| b.speed.total_cmp(&a.speed));
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn user_data_round_trips_and_keeps_the_role_in_the_low_byte() {
        for b in [
            Body::Room,
            Body::Destination,
            Body::Obstacle(0),
            Body::Obstacle(7),
            Body::Target,
            Body::Arm,
        ] {
            assert_eq!(Body::from_user_data(b.user_data()), b);
        }
        assert_eq!(Body::Obstacle(7).user_data() & 0xff, 2);
        assert_eq!(Body::Obstacle(3).mask_code(), 5);
    }

    #[test]
    fn the_log_keeps_the_fastest_contact_per_type_and_pair_whatever_the_order() {
        let mut log = ContactLog::default();
        let c = |bodies, speed| DamagingContact {
            kind: CollisionType::TO,
            bodies,
            point: [speed; 3],
            speed,
        };
        log.record(c([Body::Target, Body::Obstacle(1)], 0.2));
        log.record(c([Body::Obstacle(1), Body::Target], 0.5));
        log.record(c([Body::Target, Body::Obstacle(1)], 0.3));
        log.record(c([Body::Target, Body::Obstacle(2)], 0.15));
        let kept = log.contacts();
        assert_eq!(kept.len(), 2);
        assert_eq!(kept[0].speed, 0.5);
        assert_eq!(kept[0].bodies, [Body::Obstacle(1), Body::Target]);
        assert_eq!(kept[1].bodies, [Body::Obstacle(2), Body::Target]);
    }
}
