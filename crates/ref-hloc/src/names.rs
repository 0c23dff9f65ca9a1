//! hloc's names of image pairs in `matches.h5` (`hloc/utils/parsers.py` and `io.py`).

/// How a pair's group is named.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PairNaming {
    /// Current hloc: `name0.replace('/', '-') + '/' + name1.replace('/', '-')`, two nested
    /// groups.
    #[default]
    Current,
    /// Older hloc: the same with `_` between the two names, one flat group.
    Old,
}

/// hloc's `names_to_pair(name0, name1)`: the group of the pair in current files.
pub fn names_to_pair(name0: &str, name1: &str) -> String {
    format!("{}/{}", name0.replace('/', "-"), name1.replace('/', "-"))
}

/// hloc's `names_to_pair_old(name0, name1)`: the group of the pair in older files.
pub fn names_to_pair_old(name0: &str, name1: &str) -> String {
    format!("{}_{}", name0.replace('/', "-"), name1.replace('/', "-"))
}

impl PairNaming {
    /// The group of `(name0, name1)` under this naming.
    pub fn key(self, name0: &str, name1: &str) -> String {
        match self {
            PairNaming::Current => names_to_pair(name0, name1),
            PairNaming::Old => names_to_pair_old(name0, name1),
        }
    }
}

/// The groups hloc's `find_pair` tries, in its order: `(group, reversed)`, where `reversed`
/// means the group's `matches0` runs from `name1`'s keypoints to `name0`'s.
pub fn candidates(name0: &str, name1: &str) -> [(String, bool); 4] {
    [
        (names_to_pair(name0, name1), false),
        (names_to_pair(name1, name0), true),
        (names_to_pair_old(name0, name1), false),
        (names_to_pair_old(name1, name0), true),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_hlocs() {
        let (a, b) = ("yellow/cam0_yaw0/00005.png", "brown/cam3_yaw45/00004.png");
        assert_eq!(names_to_pair(a, b), "yellow-cam0_yaw0-00005.png/brown-cam3_yaw45-00004.png");
        assert_eq!(names_to_pair_old(a, b), "yellow-cam0_yaw0-00005.png_brown-cam3_yaw45-00004.png");
        assert_eq!(candidates(a, b)[1], (names_to_pair(b, a), true));
    }
}
