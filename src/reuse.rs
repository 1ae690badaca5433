//! `clone_reusing!`: `Clone` for plain structs whose `clone_from` reuses the destination's
//! allocations field by field (derived `Clone` re-allocates every `String` and `Vec`). Used for
//! the state that `Env::simulate` copies into its scratch environment before every candidate.
//!
//! The field list is destructured without `..`, so adding a field to a struct without adding it
//! here is a compile error, never a silently stale copy.

macro_rules! clone_reusing {
    ($ty:ident { $($field:ident),* $(,)? }) => {
        impl Clone for $ty {
            fn clone(&self) -> Self {
                let $ty { $($field),* } = self;
                $ty { $($field: Clone::clone($field)),* }
            }

            fn clone_from(&mut self, source: &Self) {
                let $ty { $($field),* } = source;
                $(Clone::clone_from(&mut self.$field, $field);)*
            }
        }
    };
}
