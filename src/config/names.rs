//! ROS 2 names as the config writes them: which strings are node names, namespaces and topic
//! names (absolute `/odom`, relative `odom` or `kettle/odom`, private `~/odom`), and how a name
//! resolves in a namespace. ROS 2's rules for topic names:
//! a part is letters, digits and underscores and does not start with a digit; parts are joined
//! by single slashes. A topic name is parsed into its kind ([`TopicName`]), which says how it
//! resolves; the node applies them through [`super::node::NodeConfig::topic_name`].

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

/// A topic name by its kind, as ROS 2 resolves it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TopicName<'a> {
    /// `/odom`: itself wherever it is used.
    Absolute(&'a str),
    /// `odom`, `kettle/odom`: under the namespace it is used in.
    Relative(&'a str),
    /// `~` or `~/enable`: under the node's fully qualified name; holds what follows the `~`.
    Private(&'a str),
}

impl<'a> TopicName<'a> {
    /// `name` as a topic name, or `None` where it is not one.
    pub fn parse(name: &'a str) -> Option<Self> {
        match name.strip_prefix('~') {
            Some(rest) if rest.is_empty() || rest.strip_prefix('/').is_some_and(is_relative) => {
                Some(Self::Private(rest))
            }
            Some(_) => None,
            None if is_absolute(name) => Some(Self::Absolute(name)),
            None if is_relative(name) => Some(Self::Relative(name)),
            None => None,
        }
    }

    /// The fully resolved name in `namespace` (`""` or absolute) of the node `node` (its fully
    /// qualified name, `/robot1/apc`).
    pub fn resolve(self, namespace: &str, node: &str) -> String {
        match self {
            Self::Absolute(n) => n.to_string(),
            Self::Relative(n) => resolve(namespace, n),
            Self::Private(rest) => format!("{node}{rest}"),
        }
    }
}

/// A topic name: absolute (`/odom`), relative (`odom`, `kettle/odom`) or private (`~`,
/// `~/odom`).
pub fn is_topic_name(name: &str) -> bool {
    TopicName::parse(name).is_some()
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

    #[test]
    fn a_topic_name_of_each_kind_resolves_as_its_kind_says() {
        let node = "/robot1/apc";
        let at = |name| {
            TopicName::parse(name)
                .unwrap()
                .resolve("/robot1/env0", node)
        };
        assert_eq!(
            TopicName::parse("/odom"),
            Some(TopicName::Absolute("/odom"))
        );
        assert_eq!(at("/odom"), "/odom");
        assert_eq!(at("kettle/odom"), "/robot1/env0/kettle/odom");
        assert_eq!(at("~/enable"), "/robot1/apc/enable");
        assert_eq!(at("~"), "/robot1/apc");
        assert_eq!(TopicName::parse("~enable"), None);
        assert_eq!(TopicName::parse("a//b"), None);
    }
}
