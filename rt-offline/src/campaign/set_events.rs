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
