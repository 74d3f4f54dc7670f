//! A scenario's event for some sets only: `sets = ["name", ...]` in a `[[scenario.events]]`.
//!
//! A scenario's events apply to every set, but the sets of a campaign may run plugins whose
//! parameters have other names (the crane MPC's `setpoint_cart_pos` is the generic NMPC's
//! `xref.cart_pos`). An event with `sets` goes into the runs of the sets it lists only, and
//! the key itself is removed from the expanded run file, which stays an ordinary run file.

use toml::Value;

use super::{CampaignError, Node, Overlay, Tree};

/// The key of an event that lists its sets.
pub(super) const KEY: &str = "sets";

/// Every `sets` of the scenarios' events is a non-empty array of set names; a set's own
/// events take none (they apply to that set only).
pub(super) fn check(sets: &[Overlay], scenarios: &[Overlay]) -> Result<(), CampaignError> {
    let known: Vec<&str> = sets.iter().map(|s| s.name.as_str()).collect();
    for set in sets {
        for (i, ev) in events(&set.tree).iter().enumerate() {
            if let Some(Node::Leaf(_, origin)) = field(ev) {
                return Err(CampaignError(format!(
                    "{origin}: set {}: events[{i}].{KEY}: is for a [[scenario]]'s events; a [[set]]'s own events apply to that set only",
                    set.name
                )));
            }
        }
    }
    for sc in scenarios {
        for (i, ev) in events(&sc.tree).iter().enumerate() {
            let Some(node) = field(ev) else { continue };
            let here = |msg: String| {
                CampaignError(format!(
                    "{}: scenario {}: events[{i}].{KEY}: {msg}",
                    node.origin(),
                    sc.name
                ))
            };
            let Node::Leaf(Value::Array(names), _) = node else {
                return Err(here("must be an array of set names".into()));
            };
            if names.is_empty() {
                return Err(here(
                    "is empty: the event would apply to no set (leave it out for every set)".into(),
                ));
            }
            for n in names {
                match n {
                    Value::String(s) if known.contains(&s.as_str()) => {}
                    Value::String(s) => {
                        return Err(here(format!(
                            "'{s}' is not a [[set]] of this campaign (its sets: {})",
                            known.join(", ")
                        )))
                    }
                    other => {
                        return Err(here(format!(
                            "must be an array of set names, got {}",
                            other.type_str()
                        )))
                    }
                }
            }
        }
    }
    Ok(())
}

/// Keeps the events of the merged run-file `tree` that apply to `set` (those without `sets`
/// and those that list it), without their `sets` key.
pub(super) fn select(tree: &mut Tree, set: &str) {
    let Some(Node::Events(list, _)) = tree.get_mut("events") else {
        return;
    };
    list.retain(|ev| match field(ev) {
        Some(Node::Leaf(Value::Array(names), _)) => names.iter().any(|n| n.as_str() == Some(set)),
        _ => true,
    });
    for ev in list.iter_mut() {
        if let Node::Table(t, _) = ev {
            t.remove(KEY);
        }
    }
    if list.is_empty() {
        tree.remove("events");
    }
}

fn events(tree: &Tree) -> &[Node] {
    match tree.get("events") {
        Some(Node::Events(list, _)) => list,
        _ => &[],
    }
}

fn field(ev: &Node) -> Option<&Node> {
    match ev {
        Node::Table(t, _) => t.get(KEY),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;
    use std::rc::Rc;

    use super::super::Origin;
    use super::*;

    fn leaf(v: Value) -> Node {
        Node::Leaf(v, origin())
    }

    fn origin() -> Origin {
        Origin {
            file: Rc::new(PathBuf::from("c.toml")),
            line: 7,
        }
    }

    /// An event at `step`, for `sets` (none: every set).
    fn event(step: i64, sets: Option<&[&str]>) -> Node {
        let mut t = Tree::new();
        t.insert("step".into(), leaf(Value::Integer(step)));
        if let Some(s) = sets {
            let names = s.iter().map(|n| Value::String(n.to_string())).collect();
            t.insert(KEY.into(), leaf(Value::Array(names)));
        }
        Node::Table(t, origin())
    }

    fn steps(tree: &Tree) -> Vec<i64> {
        events(tree)
            .iter()
            .map(|e| match e {
                Node::Table(t, _) => {
                    assert!(!t.contains_key(KEY), "the key stays in the run file");
                    t["step"].to_value().as_integer().unwrap()
                }
                _ => panic!("not a table"),
            })
            .collect()
    }

    #[test]
    fn an_event_goes_to_the_sets_it_lists_and_loses_the_key() {
        let mut tree = Tree::new();
        let list = vec![
            event(1, None),
            event(2, Some(&["a"])),
            event(3, Some(&["b", "a"])),
            event(4, Some(&["b"])),
        ];
        tree.insert("events".into(), Node::Events(list, origin()));
        let (mut a, mut b, mut c) = (tree.clone(), tree.clone(), tree);
        select(&mut a, "a");
        select(&mut b, "b");
        select(&mut c, "c");
        assert_eq!(steps(&a), [1, 2, 3]);
        assert_eq!(steps(&b), [1, 3, 4]);
        assert_eq!(steps(&c), [1]);
        // No event left: no [[events]] at all.
        let mut only = Tree::new();
        only.insert(
            "events".into(),
            Node::Events(vec![event(2, Some(&["a"]))], origin()),
        );
        select(&mut only, "b");
        assert!(!only.contains_key("events"));
    }
}
