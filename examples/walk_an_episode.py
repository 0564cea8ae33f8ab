"""Walk the first val_unseen episode a little, by hand, and score it with the VLN-CE metrics."""

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation import metrics
from tsnav.services.sim.world import Action, World
from tsnav.world.generator import generate_house

episode = find_episode("val_unseen:0")
print(episode.instruction)
world = World(generate_house(episode.scene))
world.reset(*episode.start_position, episode.start_heading)
pano = world.panorama()  # rgb (12,224,224,3), depth (12,256,256) metres, objects/rooms (12,128,128)
print("panorama", pano.rgb.shape, pano.depth.shape, pano.objects.shape)
world.move_to(0.5, 1.0)  # turn about 30 degrees right (clockwise-positive), then walk 1 m
world.step(Action.STOP)
field = world.grid.field(episode.goal_position)
result = metrics.score_episode(
    world.trajectory,
    episode.reference_path,
    field.distance,
    stopped=world.stopped,
    shortest_distance=episode.geodesic_distance,
)
print({k: round(v, 3) for k, v in result.as_dict().items()})
world.close()
