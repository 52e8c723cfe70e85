//! Fixed tables with one value per segment ([`PerSegment`]) or per joint ([`PerJoint`]), indexed by the
//! body part itself: a table always has exactly one entry for each of the 17 segments or 16 joints, so
//! no code indexes a bare array by position or can read another part's value.
//!
//! A table serialises as the plain array in `Segment::ALL` / `Joint::ALL` order.

use std::ops::{Index, IndexMut};

use serde::{Deserialize, Serialize};

use super::{Joint, Segment};

macro_rules! per_part_table {
    ($(#[$doc:meta])* $name:ident, $key:ident) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
        #[serde(transparent)]
        pub struct $name<T>([T; $key::COUNT]);

        impl<T> $name<T> {
            /// A table whose entry for each part is `f(part)`, called in the order of the key type's `ALL`.
            pub fn from_fn(mut f: impl FnMut($key) -> T) -> Self {
                Self(std::array::from_fn(|i| f($key::ALL[i])))
            }

            /// Each part with its value, in the order of the key type's `ALL`.
            pub fn iter(&self) -> impl ExactSizeIterator<Item = ($key, &T)> + '_ {
                $key::ALL.into_iter().zip(self.0.iter())
            }

            /// The values alone, in the order of the key type's `ALL`.
            pub fn values(&self) -> std::slice::Iter<'_, T> {
                self.0.iter()
            }

            /// The values alone, mutable.
            pub fn values_mut(&mut self) -> std::slice::IterMut<'_, T> {
                self.0.iter_mut()
            }

            /// A table of `f(value)` for every entry, like `array::map`.
            pub fn map<U>(self, f: impl FnMut(T) -> U) -> $name<U> {
                $name(self.0.map(f))
            }

            /// The values as a plain array in the order of the key type's `ALL` (GPU buffers, file formats that list every part).
            pub fn as_array(&self) -> &[T; $key::COUNT] {
                &self.0
            }

        }

        impl<T: Clone> $name<T> {
            /// A table with `value` for every part.
            pub fn splat(value: T) -> Self {
                Self::from_fn(|_| value.clone())
            }
        }

        impl<T: Default> Default for $name<T> {
            fn default() -> Self {
                Self::from_fn(|_| T::default())
            }
        }

        impl<T> Index<$key> for $name<T> {
            type Output = T;
            fn index(&self, part: $key) -> &T {
                &self.0[part.index()]
            }
        }

        impl<T> IndexMut<$key> for $name<T> {
            fn index_mut(&mut self, part: $key) -> &mut T {
                &mut self.0[part.index()]
            }
        }
    };
}

per_part_table!(
    /// One value for each of the 17 segments (forearm, hand, 5 × 3 digit segments), indexed by [`Segment`].
    PerSegment,
    Segment
);

per_part_table!(
    /// One value for each of the 16 joints (wrist, 5 × 3 digit joints), indexed by [`Joint`].
    PerJoint,
    Joint
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::{Finger, StripPosition};

    #[test]
    fn a_table_holds_one_value_per_part_in_order() {
        let names = PerSegment::from_fn(Segment::name);
        assert_eq!(names.values().count(), Segment::COUNT);
        for (k, (s, name)) in names.iter().enumerate() {
            assert_eq!(*name, s.name());
            assert_eq!(Segment::ALL[k], s);
        }
        let tip = Segment::Digit(Finger::Little, StripPosition::Distal);
        assert_eq!(names[tip], "little_distal");

        let mut counts = PerJoint::splat(0_u32);
        counts[Joint::Pip(Finger::Ring)] += 2;
        let doubled = counts.map(|c| c * 2);
        assert_eq!(doubled[Joint::Pip(Finger::Ring)], 4);
        assert_eq!(doubled.values().sum::<u32>(), 4);
        assert_eq!(
            PerJoint::from_fn(|j| j.name())[Joint::ThumbCmc],
            "thumb_cmc"
        );
    }

    #[test]
    fn a_table_serializes_as_the_plain_array() -> Result<(), serde_json::Error> {
        let t = PerJoint::from_fn(|j| j.is_hinge());
        let json = serde_json::to_string(&t)?;
        let plain: [bool; Joint::COUNT] = serde_json::from_str(&json)?;
        assert_eq!(&plain, t.as_array());
        let back: PerJoint<bool> = serde_json::from_str(&json)?;
        assert_eq!(back, t);
        Ok(())
    }
}
