//! The command-line spellings of a placing request (`x,y,w,h`, `w,h,l`, `fx,fy,cx,cy`, a
//! camera height), parsed and checked once for every binary. Errors name the value and
//! the rule; the caller's argument parser adds the flag.

use std::str::FromStr;

use crate::error::InvalidReason;
use crate::format::{Intrinsics, Roi, TargetSize, check_camera_height};

/// A spelling that does not parse (a flag's value, a split, a collision type); names the
/// value and the rule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    /// Not the expected layout.
    #[error("'{value}': expected {expected}")]
    Layout {
        /// The text given.
        value: String,
        /// The layout wanted, in words.
        expected: &'static str,
    },
    /// A number that is NaN or infinite.
    #[error("'{value}': {number} is not a finite number")]
    NotFinite {
        /// The text given.
        value: String,
        /// The offending number.
        number: f32,
    },
    /// A value that parses but breaks its rule.
    #[error("'{value}': {reason}")]
    Invalid {
        /// The text given.
        value: String,
        /// The rule it breaks.
        reason: InvalidReason,
    },
    /// Not one of a closed list of names.
    #[error("{what} '{value}' is not one of {choices}")]
    Unknown {
        /// What was named (`split`, `collision type`, ...).
        what: &'static str,
        /// The text given.
        value: String,
        /// The names allowed.
        choices: &'static str,
    },
}

impl ParseError {
    /// `value` does not have the layout `expected`.
    pub fn layout(value: &str, expected: &'static str) -> Self {
        Self::Layout {
            value: value.to_string(),
            expected,
        }
    }

    /// `value` breaks the rule `reason`.
    pub fn invalid(value: &str, reason: InvalidReason) -> Self {
        Self::Invalid {
            value: value.to_string(),
            reason,
        }
    }
}

/// `FromStr` and `Display` for an enum of fieldless variants named from a closed list: each
/// variant prints as its first name and parses from any of its names; any other text is a
/// [`ParseError::Unknown`] naming `what` and the choices. A variant left out of the list
/// does not compile (`Display` matches every variant).
///
/// ```
/// #[derive(Debug, PartialEq)]
/// enum Side { Left, Right }
/// ponnet_domain::closed_names!(Side, "side", Left => "left" | "l", Right => "right");
/// assert_eq!("l".parse::<Side>(), Ok(Side::Left));
/// assert_eq!(Side::Right.to_string(), "right");
/// let err = "up".parse::<Side>().unwrap_err().to_string();
/// assert_eq!(err, "side 'up' is not one of left, right");
/// ```
#[macro_export]
macro_rules! closed_names {
    ($ty:ty, $what:literal, $($variant:ident => $name:literal $(| $alias:literal)*),+ $(,)?) => {
        impl ::std::str::FromStr for $ty {
            type Err = $crate::ParseError;

            #[doc = concat!("One of: ", $("`", $name, "` ",)+ "(", $what, ").")]
            fn from_str(s: &str) -> ::std::result::Result<Self, Self::Err> {
                match s {
                    $($name $(| $alias)* => Ok(Self::$variant),)+
                    other => Err($crate::ParseError::Unknown {
                        what: $what,
                        value: other.to_string(),
                        choices: $crate::closed_names!(@choices $($name),+),
                    }),
                }
            }
        }

        impl ::std::fmt::Display for $ty {
            fn fmt(&self, f: &mut ::std::fmt::Formatter<'_>) -> ::std::fmt::Result {
                f.write_str(match self {
                    $(Self::$variant => $name,)+
                })
            }
        }
    };
    (@choices $first:literal $(, $rest:literal)*) => {
        concat!($first $(, ", ", $rest)*)
    };
}

/// `N` comma-separated finite numbers.
fn floats<const N: usize>(s: &str, expected: &'static str) -> Result<[f32; N], ParseError> {
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| ParseError::layout(s, expected))?;
    if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
        return Err(ParseError::NotFinite {
            value: s.to_string(),
            number: *bad,
        });
    }
    v.try_into().map_err(|_| ParseError::layout(s, expected))
}

/// `fx,fy,cx,cy` in pixels: positive finite focal lengths, a finite principal point.
impl FromStr for Intrinsics {
    type Err = ParseError;

    fn from_str(s: &str) -> Result<Self, ParseError> {
        let [fx, fy, cx, cy] = floats::<4>(s, "4 comma-separated numbers (fx,fy,cx,cy)")?;
        let k = Intrinsics { fx, fy, cx, cy };
        k.check().map_err(|e| ParseError::invalid(s, e))?;
        Ok(k)
    }
}

/// `x,y,w,h` in whole pixels (inside the frame is checked once the image is known).
impl FromStr for Roi {
    type Err = ParseError;

    fn from_str(s: &str) -> Result<Self, ParseError> {
        let expected = "4 comma-separated whole pixel counts ≥ 0 (x,y,w,h)";
        let v: Vec<u32> = s
            .split(',')
            .map(|x| x.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .map_err(|_| ParseError::layout(s, expected))?;
        let [x, y, w, h]: [u32; 4] = v.try_into().map_err(|_| ParseError::layout(s, expected))?;
        Ok(Roi { x, y, w, h })
    }
}

/// `w,h,l` in metres, each checked (see [`crate::format::check_metres`]).
impl FromStr for TargetSize {
    type Err = ParseError;

    fn from_str(s: &str) -> Result<Self, ParseError> {
        let [w, h, l] = floats::<3>(s, "3 comma-separated numbers (w,h,l)")?;
        let t = TargetSize { w, h, l };
        t.check().map_err(|e| ParseError::invalid(s, e))?;
        Ok(t)
    }
}

/// A camera height in metres, checked (see [`check_camera_height`]).
pub fn parse_camera_height(s: &str) -> Result<f32, ParseError> {
    let h: f32 = s
        .trim()
        .parse()
        .map_err(|_| ParseError::layout(s, "a number (metres)"))?;
    check_camera_height(h).map_err(|e| ParseError::invalid(s, e))?;
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spellings_and_their_rules() {
        assert_eq!(
            "1, 2,3,4".parse::<Roi>(),
            Ok(Roi {
                x: 1,
                y: 2,
                w: 3,
                h: 4
            })
        );
        assert!(
            "1,2,3"
                .parse::<Roi>()
                .unwrap_err()
                .to_string()
                .contains("x,y,w,h")
        );
        assert!("-1,2,3,4".parse::<Roi>().is_err());
        let t: TargetSize = "0.07,0.12,0.07".parse().unwrap();
        assert_eq!((t.w, t.h, t.l), (0.07, 0.12, 0.07));
        assert!(
            "0.07,nan,0.07"
                .parse::<TargetSize>()
                .unwrap_err()
                .to_string()
                .contains("finite")
        );
        assert!("0.07,-1,0.07".parse::<TargetSize>().is_err());
        assert!("577,577,320,240".parse::<Intrinsics>().is_ok());
        assert!("0,577,320,240".parse::<Intrinsics>().is_err());
        assert_eq!(parse_camera_height("1.1"), Ok(1.1));
        assert!(parse_camera_height("-1").is_err());
        assert!(
            parse_camera_height("high")
                .unwrap_err()
                .to_string()
                .contains("metres")
        );
        assert!(matches!(
            "0.07,-1,0.07".parse::<TargetSize>(),
            Err(ParseError::Invalid { .. })
        ));
    }

    #[test]
    fn a_split_parses_from_each_of_its_names_and_prints_its_first() {
        use crate::format::Split;
        for (text, split) in [
            ("train", Split::Train),
            ("valid", Split::Valid),
            ("val", Split::Valid),
            ("validation", Split::Valid),
            ("test", Split::Test),
        ] {
            assert_eq!(text.parse::<Split>(), Ok(split));
        }
        let printed: Vec<String> = [Split::Train, Split::Valid, Split::Test]
            .iter()
            .map(Split::to_string)
            .collect();
        assert_eq!(printed, ["train", "valid", "test"]);
        assert_eq!(
            "Test".parse::<Split>().unwrap_err().to_string(),
            "split 'Test' is not one of train, valid, test"
        );
    }
}
