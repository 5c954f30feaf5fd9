"""Light linking, shadow linking and light groups as Blender defines them (bpy side): which
emitter lights which object, which objects block which emitter's shadow rays, and the light
group of every emitter, in the form Cycles builds from them (light sets: the objects lit by the
same emitters share a set, and each set gets its own light tree).

Object > Shading > Light Linking: an emitter's Receiver (Blocker) collection lists objects, and
child collections, as Include or Exclude. An excluded object is not lit (does not block); when
the collection includes anything, only what it includes is lit (blocks); an emitter without a
collection lights every object (and every object blocks it).

Only the export: the core needs light sets, per-ray blocker sets and per-group results to
render them (README, "Simulated and named": light linking is named until then)."""
from dataclasses import dataclass, field


@dataclass(frozen=True)
class LinkRule:
    """Which objects an emitter's Receiver or Blocker collection takes in (object names)."""
    include: frozenset = frozenset()
    exclude: frozenset = frozenset()

    def takes(self, name):
        if name in self.exclude:
            return False
        return name in self.include if self.include else True


def _rule(collection):
    """The LinkRule of a light-linking collection: its objects and, recursively, its children's,
    each with the link state of the entry that brought it in (the outermost wins)."""
    inc, exc = set(), set()

    def walk(coll, state):
        for ob, co in zip(coll.objects, coll.collection_objects):
            s = state or co.light_linking.link_state
            (inc if s == 'INCLUDE' else exc).add(ob.name)
        for child, cc in zip(coll.children, coll.collection_children):
            walk(child, state or cc.light_linking.link_state)

    walk(collection, None)
    return LinkRule(frozenset(inc - exc), frozenset(exc))


@dataclass
class Linking:
    """Light and shadow links of a scene's emitters, and its light groups."""
    receivers: dict = field(default_factory=dict)  # emitter object name -> LinkRule (absent: lights all)
    blockers: dict = field(default_factory=dict)  # emitter object name -> LinkRule (absent: all block)
    groups: dict = field(default_factory=dict)  # emitter object name (or "world") -> light group name
    group_names: list = field(default_factory=list)  # the view layer's light groups, in order

    @property
    def any_links(self):
        return bool(self.receivers or self.blockers)

    def lights(self, emitter, receiver):
        rule = self.receivers.get(emitter)
        return True if rule is None else rule.takes(receiver)

    def blocks(self, emitter, blocker):
        rule = self.blockers.get(emitter)
        return True if rule is None else rule.takes(blocker)

    def light_sets(self, emitters, receivers):
        """(set id per receiver, emitters of each set) as Cycles forms light sets: receivers lit
        by the same emitters share one (set 0: lit by every emitter)."""
        everyone = tuple(emitters)
        sets = {everyone: 0}
        ids = []
        for r in receivers:
            key = tuple(e for e in emitters if self.lights(e, r))
            ids.append(sets.setdefault(key, len(sets)))
        return ids, [list(k) for k in sorted(sets, key=sets.get)]


def export_linking(objects, view_layer, world=None):
    """The Linking of the emitters among `objects` (lights and meshes with a light_linking)."""
    out = Linking(group_names=[g.name for g in getattr(view_layer, "lightgroups", ())])
    for ob in objects:
        ll = getattr(ob, "light_linking", None)
        if ll is not None and ll.receiver_collection is not None:
            out.receivers[ob.name] = _rule(ll.receiver_collection)
        if ll is not None and ll.blocker_collection is not None:
            out.blockers[ob.name] = _rule(ll.blocker_collection)
        group = getattr(ob, "lightgroup", "")
        if group:
            out.groups[ob.name] = group
    if world is not None and getattr(world, "lightgroup", ""):
        out.groups["world"] = world.lightgroup
    return out
