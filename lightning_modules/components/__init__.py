"""Plain ``nn.Module`` building blocks; nothing here knows about Lightning."""
