//! The command-line spellings of a placing request (`x,y,w,h`, `w,h,l`, `fx,fy,cx,cy`, a
//! camera height), parsed and checked once for every binary. Errors name the value and
//! the rule; the caller's argument parser adds the flag.

use std::str::FromStr;

use crate::format::{Intrinsics, Roi, TargetSize, check_camera_height};

/// `N` comma-separated finite numbers.
fn floats<const N: usize>(s: &str, layout: &str) -> Result<[f32; N], String> {
    let expected = || format!("'{s}': expected {N} comma-separated numbers ({layout})");
    let v: Vec<f32> = s
        .split(',')
        .map(|x| x.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| expected())?;
    if let Some(bad) = v.iter().find(|x| !x.is_finite()) {
        return Err(format!("'{s}': {bad} is not a finite number"));
    }
    v.try_into().map_err(|_| expected())
}

/// `fx,fy,cx,cy` in pixels: positive finite focal lengths, a finite principal point.
impl FromStr for Intrinsics {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let [fx, fy, cx, cy] = floats::<4>(s, "fx,fy,cx,cy")?;
        let k = Intrinsics { fx, fy, cx, cy };
        k.check().map_err(|e| e.to_string())?;
        Ok(k)
    }
}

/// `x,y,w,h` in whole pixels (inside the frame is checked once the image is known).
impl FromStr for Roi {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let expected =
            || format!("'{s}': expected 4 comma-separated whole pixel counts ≥ 0 (x,y,w,h)");
        let v: Vec<u32> = s
            .split(',')
            .map(|x| x.trim().parse::<u32>())
            .collect::<Result<_, _>>()
            .map_err(|_| expected())?;
        let [x, y, w, h]: [u32; 4] = v.try_into().map_err(|_| expected())?;
        Ok(Roi { x, y, w, h })
    }
}

/// `w,h,l` in metres, each checked (see [`crate::format::check_metres`]).
impl FromStr for TargetSize {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let [w, h, l] = floats::<3>(s, "w,h,l")?;
        let t = TargetSize { w, h, l };
        t.check().map_err(|e| e.to_string())?;
        Ok(t)
    }
}

/// A camera height in metres, checked (see [`check_camera_height`]).
pub fn parse_camera_height(s: &str) -> Result<f32, String> {
    let h: f32 = s
        .trim()
        .parse()
        .map_err(|_| format!("'{s}': expected a number (metres)"))?;
    check_camera_height(h).map_err(|e| e.to_string())?;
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
        assert!("1,2,3".parse::<Roi>().unwrap_err().contains("x,y,w,h"));
        assert!("-1,2,3,4".parse::<Roi>().is_err());
        let t: TargetSize = "0.07,0.12,0.07".parse().unwrap();
        assert_eq!((t.w, t.h, t.l), (0.07, 0.12, 0.07));
        assert!(
            "0.07,nan,0.07"
                .parse::<TargetSize>()
                .unwrap_err()
                .contains("finite")
        );
        assert!("0.07,-1,0.07".parse::<TargetSize>().is_err());
        assert!("577,577,320,240".parse::<Intrinsics>().is_ok());
        assert!("0,577,320,240".parse::<Intrinsics>().is_err());
        assert_eq!(parse_camera_height("1.1"), Ok(1.1));
        assert!(parse_camera_height("-1").is_err());
        assert!(parse_camera_height("high").unwrap_err().contains("metres"));
    }
}
