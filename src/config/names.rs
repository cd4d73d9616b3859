//! ROS 2 names as the config writes them: which strings are node names, namespaces and topic
//! names (absolute `/odom`, relative `odom` or `kettle/odom`, private `~/odom`), and how a name
//! resolves in a namespace. ROS 2's rules for topic names:
//! a part is letters, digits and underscores and does not start with a digit; parts are joined
//! by single slashes. The node applies them through [`super::node::NodeConfig::topic_name`].

/// One part of a name: letters, digits and underscores, not starting with a digit.
fn is_part(p: &str) -> bool {
    !p.is_empty()
        && !p.starts_with(|c: char| c.is_ascii_digit())
        && p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// A node name: letters, digits and underscores, no slash.
pub fn is_node_name(name: &str) -> bool {
    !name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// An absolute name or namespace: `/robot1`, `/sim/env1`.
pub fn is_absolute(name: &str) -> bool {
    name.strip_prefix('/')
        .is_some_and(|rest| rest.split('/').all(is_part))
}

/// A relative name: `env0`, `kettle/odom`.
pub fn is_relative(name: &str) -> bool {
    !name.starts_with('/') && name.split('/').all(is_part)
}

/// A topic name: absolute (`/odom`), relative (`odom`, `kettle/odom`) or private (`~`,
/// `~/odom`).
pub fn is_topic_name(name: &str) -> bool {
    match name.strip_prefix('~') {
        Some("") => true,
        Some(rest) => rest.strip_prefix('/').is_some_and(is_relative),
        None => is_absolute(name) || is_relative(name),
    }
}

/// ROS 2 name resolution of `name` in `namespace` (`""` or absolute): an absolute name is
/// itself, a relative one joins the namespace. (`~` names are the node's business:
/// [`super::node::NodeConfig::topic_name`].) `("/env0", "odom")` is `/env0/odom`, `("", "odom")`
/// is `/odom`, `("/env0", "/odom")` is `/odom`.
pub fn resolve(namespace: &str, name: &str) -> String {
    if name.starts_with('/') {
        name.to_string()
    } else if namespace.is_empty() || namespace == "/" {
        format!("/{name}")
    } else {
        format!("{}/{name}", namespace.trim_end_matches('/'))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_resolve_as_ros_2_resolves_them() {
        assert_eq!(resolve("", "odom"), "/odom");
        assert_eq!(resolve("/env1", "kettle/odom"), "/env1/kettle/odom");
        assert_eq!(resolve("/env1", "/odom"), "/odom");
        assert!(is_absolute("/env0") && is_relative("env0") && is_relative("a/b"));
        assert!(!is_absolute("/0env") && !is_relative("a b") && !is_absolute("/"));
        assert!(
            is_topic_name("/apc/step") && is_topic_name("apc/step") && is_topic_name("~/enable")
        );
        assert!(!is_topic_name("/apc//step") && !is_topic_name("/") && !is_topic_name("~enable"));
        assert!(!is_topic_name("odom/") && !is_topic_name("9odom"));
        assert!(is_node_name("apc_2") && !is_node_name("") && !is_node_name("a/b"));
    }
}
