//! The names of the calibration poses as the participant is told them
//! ("Hold: elbow flexed"), made from the protocol's motion text
//! (`elbow flexion / extension`): the first movement of an `A / B` pair is
//! the up pose (cursor to the top), the second the down pose, neutral is
//! relaxed. Pure text in, text out; it knows no screen and no engine.

use super::Pose;

/// How the participant is asked to hold `pose` of `motion` (a placement's
/// prescribed motion or the self-selected choice, `A / B`). 2-DOF and
/// motions without the `A / B` form name the pose by where it moves the
/// cursor.
pub fn pose_name(motion: &str, pose: Pose, two_dof: bool) -> String {
    if pose == Pose::Neutral {
        return "relaxed (neutral)".into();
    }
    let split = motion.split_once('/').map(|(a, b)| (a.trim(), b.trim()));
    match (pose, split, two_dof) {
        (Pose::Up, Some((a, _)), false) if !a.is_empty() => held(a),
        (Pose::Down, Some((a, b)), false) if !b.is_empty() => {
            // "elbow flexion / extension": the second movement shares the
            // first's body part unless it names its own.
            let mut words: Vec<&str> = a.split_whitespace().collect();
            if b.split_whitespace().count() == 1 && words.len() > 1 {
                words.pop();
                format!("{} {}", words.join(" "), held(b))
            } else {
                held(b)
            }
        }
        (Pose::Up, _, _) if !two_dof && !motion.trim().is_empty() => {
            format!("{} (cursor to the top)", motion.trim())
        }
        (Pose::Down, _, _) if !motion.trim().is_empty() => {
            format!("the opposite of {} (cursor to the bottom)", motion.trim())
        }
        (Pose::Up, _, _) => "the up movement (cursor to the top)".into(),
        (Pose::Right, _, _) => "the right movement (cursor to the right)".into(),
        _ => "the down movement (cursor to the bottom)".into(),
    }
}

/// "elbow flexion" → "elbow flexed": the last word as the state it leaves
/// the body part in, where that word is known; else the words as they are.
fn held(phrase: &str) -> String {
    let mut words: Vec<String> = phrase.split_whitespace().map(str::to_string).collect();
    if let Some(last) = words.last_mut() {
        *last = participle(last);
    }
    words.join(" ")
}

fn participle(word: &str) -> String {
    let lower = word.to_lowercase();
    let known = [
        ("flexion", "flexed"),
        ("extension", "extended"),
        ("supination", "supinated"),
        ("pronation", "pronated"),
        ("abduction", "abducted"),
        ("adduction", "adducted"),
        ("elevation", "elevated"),
        ("depression", "depressed"),
        ("protraction", "protracted"),
        ("retraction", "retracted"),
        ("inversion", "inverted"),
        ("eversion", "everted"),
        ("contraction", "contracted"),
        ("close", "closed"),
        ("closing", "closed"),
        ("opening", "open"),
        ("clench", "clenched"),
        ("shrug", "shrugged"),
    ];
    if let Some((_, p)) = known.iter().find(|(w, _)| *w == lower) {
        return (*p).to_string();
    }
    // rotation → rotated, deviation → deviated.
    if let Some(stem) = lower.strip_suffix("ation") {
        return format!("{stem}ated");
    }
    word.to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_movements_of_a_pair_name_the_up_and_down_poses() {
        let m = "elbow flexion / extension";
        assert_eq!(pose_name(m, Pose::Up, false), "elbow flexed");
        assert_eq!(pose_name(m, Pose::Down, false), "elbow extended");
        assert_eq!(pose_name(m, Pose::Neutral, false), "relaxed (neutral)");
        let m = "forearm supination / pronation";
        assert_eq!(pose_name(m, Pose::Down, false), "forearm pronated");
        assert_eq!(pose_name("hand open / close", Pose::Up, false), "hand open");
        assert_eq!(
            pose_name("hand open / close", Pose::Down, false),
            "hand closed"
        );
        assert_eq!(
            pose_name(
                "wrist radial deviation / ulnar deviation",
                Pose::Down,
                false
            ),
            "ulnar deviated"
        );
        assert_eq!(
            pose_name("neck rotation / tilt", Pose::Up, false),
            "neck rotated"
        );
    }

    #[test]
    fn other_motions_name_the_cursor_direction() {
        assert_eq!(
            pose_name("thumb tap", Pose::Up, false),
            "thumb tap (cursor to the top)"
        );
        assert_eq!(
            pose_name("", Pose::Right, true),
            "the right movement (cursor to the right)"
        );
        assert_eq!(
            pose_name("elbow flexion / extension", Pose::Up, true),
            "the up movement (cursor to the top)"
        );
    }
}
