"""The house as data and its generation from a seed: floor plans, furniture, the catalogue of
objects and room types, and top-down pictures. No MuJoCo: the sim compiles these houses, the dataset
draws its episodes on them and perception names what it sees with the catalogue."""
