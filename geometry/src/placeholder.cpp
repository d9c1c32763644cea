// placeholder until the module lands; remove when src/ has real sources
