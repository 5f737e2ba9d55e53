"""What the user asks for, as frozen validated data: expressions, plants, specs, problems."""
